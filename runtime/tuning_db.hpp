// Per-device tuning database (CLBlast's idea): measured kernel parameters keyed by op, vendor
// family, device name and driver, read from a strict line-oriented text file. One copy is
// embedded at build time from runtime/tuning/devices.tuning; $GCRAY_TUNING_FILE names an optional
// user file (written by bench_gemm_tune --write) that takes precedence over it.
//
// Format (one record per line; '#' starts a comment line, blank lines are ignored):
//   gcray-tuning 1
//   <op> | <vendor family> | <device name> | <driver version or *> | key=value key=value ...
// e.g. "gemm | pocl | pthread-haswell-AMD EPYC | * | mr=6 vw=8 nv=2". The header line must come
// before any entry; the names are compared exactly (device name as CL_DEVICE_NAME reports it,
// vendor as vendor_family() does), values are decimal integers. Anything else - a missing field,
// a duplicate key or entry, a stray character - is an InvalidArgument naming file:line, because a
// silently ignored line would silently run untuned kernels.
#pragma once

#include <memory>
#include <string>
#include <utility>
#include <vector>

namespace gcray {

struct DeviceInfo;

struct TuningEntry {
    std::string op;     // op family, e.g. "gemm"
    std::string vendor; // vendor_family() of the device: "pocl", "nvidia", "amd", "intel", ...
    std::string device; // CL_DEVICE_NAME, exactly
    std::string driver; // CL_DRIVER_VERSION, exactly, or "*" for any driver
    std::vector<std::pair<std::string, long>> fields; // key=value in file order
    std::string origin; // "file:line" it was read from (for errors about its values), or ""
};

class TuningDb {
  public:
    TuningDb() = default;
    // Parses `text`; `source` names it in errors (a path, or "<shipped ...>").
    static TuningDb parse(const std::string& text, const std::string& source);
    // Reads and parses a file; throws InvalidArgument when it cannot be read or is malformed.
    static TuningDb load(const std::string& path);

    // The entry for op on this device: one for its exact driver first, else one for driver "*".
    const TuningEntry* find(const std::string& op, const std::string& vendor,
                            const std::string& device, const std::string& driver) const;
    const TuningEntry* find(const std::string& op, const DeviceInfo& d) const;

    // Adds `e`, or replaces the entry with the same (op, vendor, device, driver) in place. `notes`
    // become comment lines right above it ("# tuned: <note>"), replacing the tuned-notes that
    // were above the old entry; other comments and entries are kept as they were.
    void upsert(TuningEntry e, const std::vector<std::string>& notes);

    // The database as file text (header, comments and entries), parseable by parse().
    std::string text() const;
    const std::vector<TuningEntry>& entries() const { return entries_; }
    const std::string& source() const { return source_; }

  private:
    std::string source_;
    // Every line of the file: comments are kept verbatim, entries as an index into entries_ so
    // that rewriting a file changes only the entry that was tuned.
    struct Line {
        std::string text; // comment or blank line (when entry < 0)
        int entry = -1;
    };
    std::vector<Line> lines_;
    std::vector<TuningEntry> entries_;
};

// One entry as a file line (no newline). Throws InvalidArgument when a name cannot be written
// (empty, or containing '|', a newline or surrounding spaces, or an op starting with '#').
std::string format_tuning_entry(const TuningEntry& e);

// Replaces `path` with `text` as one step: writes a temporary file beside it, then renames it
// over, so a reader (or a tuner killed half-way) never sees a half-written file.
void write_file_atomically(const std::string& path, const std::string& text);

// The databases the runtime consults, most preferred first: the user file named by
// $GCRAY_TUNING_FILE when it is set and non-empty (read once per distinct path, then cached),
// then the shipped one. Throws InvalidArgument when the user file is unreadable or malformed.
std::vector<std::shared_ptr<const TuningDb>> tuning_databases();
// The embedded copy of runtime/tuning/devices.tuning.
std::shared_ptr<const TuningDb> shipped_tuning();

// The first entry for op on device d in `dbs` (in order), or nullptr.
const TuningEntry* find_tuning(const std::vector<std::shared_ptr<const TuningDb>>& dbs,
                               const std::string& op, const DeviceInfo& d);

} // namespace gcray
