// The safetensors format (Hugging Face's, what PyTorch checkpoints are shared in): an 8-byte
// little-endian header length, a JSON header {name: {dtype, shape, data_offsets: [begin, end]},
// optional "__metadata__": {string: string}}, then the tensors' raw little-endian bytes. gcray's
// checkpoints are written in it so that PyTorch can load them (DESIGN.md section 6, docs/model.md).
#pragma once

#include <cstddef>
#include <cstdint>
#include <map>
#include <string>
#include <vector>

namespace gcray::io {

// One tensor of a file as its header describes it. begin, end: its byte range within the data
// section (which starts right after the header).
struct SafeTensorInfo {
    std::string name;
    std::string dtype;               // "F32", "F16", "F64", "I32", "I64" or "U8"
    std::vector<std::int64_t> shape; // [] is a 0-d scalar (one element)
    std::size_t begin = 0;
    std::size_t end = 0;

    std::size_t numel() const;
};

// Bytes per element of a dtype gcray reads and writes; 0 for any other name.
std::size_t safetensors_dtype_size(const std::string& dtype);

// A parsed, fully validated file: every tensor's bytes lie inside the data section, match its
// shape and dtype, and the tensors tile the data section exactly.
class SafeTensorsFile {
  public:
    // The path or name errors mention.
    const std::string& source() const { return source_; }
    const std::map<std::string, std::string>& metadata() const { return metadata_; }
    // In the order the header lists them.
    const std::vector<SafeTensorInfo>& tensors() const { return tensors_; }

    // nullptr when the file has no tensor of that name.
    const SafeTensorInfo* find(const std::string& name) const;
    // Throws InvalidArgument naming the file and the tensor when it is absent.
    const SafeTensorInfo& at(const std::string& name) const;
    // The raw (little-endian) bytes of a tensor: end - begin of them.
    const unsigned char* raw(const SafeTensorInfo& t) const;

    // The values as f32: F32 as stored, F16 exactly, F64 rounded to nearest (a finite value
    // beyond the f32 range is an error). Integer dtypes are an error.
    std::vector<float> read_f32(const std::string& name) const;
    // The values as int32: I32 as stored, U8 widened, I64 when every value fits. Float dtypes
    // are an error.
    std::vector<std::int32_t> read_i32(const std::string& name) const;

  private:
    friend SafeTensorsFile parse_safetensors(std::string bytes, const std::string& source_name);

    std::string source_;
    std::string bytes_; // the whole file
    std::size_t data_start_ = 0;
    std::map<std::string, std::string> metadata_;
    std::vector<SafeTensorInfo> tensors_;
    std::map<std::string, std::size_t> index_; // name -> position in tensors_
};

// Reads and validates a file. Every error is an InvalidArgument naming the file, the tensor where
// there is one, and the problem.
SafeTensorsFile read_safetensors(const std::string& path);
// The same for bytes already in memory; errors name `source_name`.
SafeTensorsFile parse_safetensors(std::string bytes, const std::string& source_name);

// A tensor to write: `data` points at numel * dtype-size bytes in host order (little-endian
// hosts only), and may be null only for tensors without elements.
struct SafeTensorOut {
    std::string name;
    std::string dtype;
    std::vector<std::int64_t> shape;
    const void* data = nullptr;
};

// The file's bytes: the tensors in the given order, packed one after the other; the header is
// compact JSON (entries in the given order, keys dtype, shape, data_offsets; "__metadata__" first
// and only when non-empty), padded with spaces to a multiple of 8 bytes. f16: F32 tensors are
// stored as F16, rounded to nearest even (a finite value beyond the f16 range is an error, not
// an infinity). Throws InvalidArgument naming the tensor for an unknown dtype, a negative
// dimension, a missing data pointer, an empty, reserved or repeated name.
std::string safetensors_bytes(const std::vector<SafeTensorOut>& tensors,
                              const std::map<std::string, std::string>& metadata, bool f16 = false);
// Writes those bytes to `path` atomically (io/atomic_file.hpp); errors name the file.
void write_safetensors(const std::string& path, const std::vector<SafeTensorOut>& tensors,
                       const std::map<std::string, std::string>& metadata, bool f16 = false);

// What a model expects of a file: a name, a shape and the dtypes it can load (empty: any).
struct ExpectedTensor {
    std::string name;
    std::vector<std::int64_t> shape;
    std::vector<std::string> dtypes;
};

// Checks that `file` holds exactly the expected tensors (or at least them, with allow_extra)
// with the expected shapes and dtypes. Throws one InvalidArgument naming the file, the number of
// problems and the first few of them, in the model's order (missing tensors, wrong shapes and
// dtypes), then the file's extra tensors, e.g.
//   "w.safetensors: 2 problems with the tensors the model expects:
//      encoder.blocks.0.attn.qkv.weight: shape [384, 128] in the file, the model expects [384, 64]
//      sdf.out.bias: missing (the model expects F32 [1])"
void require_tensors(const SafeTensorsFile& file, const std::vector<ExpectedTensor>& expected,
                     bool allow_extra = false);

// IEEE half <-> single conversions used by the reader and the writer (exposed for tests):
// f16 -> f32 is exact; f32 -> f16 rounds to nearest even, overflowing to infinity.
float f16_to_f32(std::uint16_t h);
std::uint16_t f32_to_f16(float f);

} // namespace gcray::io
