// Reports of `gcray eval` (DESIGN.md section 9): the paper's tables in Markdown (one table per
// metric, rows = methods, columns = N) and every per-subset value plus the aggregates as JSON
// ({"format": "gcray.eval", "version": 1, ...}). Files are written atomically (io/atomic_file.hpp).
#pragma once

#include "model/eval/evaluation.hpp"

#include <string>

namespace gcray::io {

// One "### <metric>" table per pose metric: a header row "| Method | N=2 | ... |", an alignment
// row, one row per method with the mean to `decimals` fixed decimals ("–" where no subset had that
// N), then a table of views registered / asked for, and the notes as a list.
std::string eval_markdown(const eval::EvalResult& result, int decimals = 3);

// The JSON text of a result (ordered keys, two-space indent).
std::string eval_json(const eval::EvalResult& result);

// Reads eval_json's text back. `where` names the source in errors (InvalidArgument for malformed
// JSON, a wrong format tag or a missing or mistyped field).
eval::EvalResult parse_eval_json(const std::string& text, const std::string& where);

void write_eval_markdown(const std::string& path, const eval::EvalResult& result);
void write_eval_json(const std::string& path, const eval::EvalResult& result);
eval::EvalResult read_eval_json(const std::string& path);

} // namespace gcray::io
