// The learning curves of a run as one PNG beside its checkpoints (issue 9): the loss terms on a
// log scale against the step, and the validation accuracies (rotation @15 deg per N, translation
// @0.1 at the largest N, F-score@0.05) against the step. Rewritten atomically as the run goes.
#pragma once

#include "train/run_log.hpp"

#include <string>

namespace gcray::train {

void write_curves_png(const std::string& path, const RunLog& log, const std::string& title);

} // namespace gcray::train
