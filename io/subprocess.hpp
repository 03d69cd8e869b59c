// Running an external program (COLMAP, for the baseline) with a wall-clock limit, its output in a
// log file, and an outcome that says how it ended instead of throwing: a tool that scores a
// baseline must survive the baseline crashing or hanging.
//
// The child runs in its own process group, so a timeout ends it together with everything it
// started (a shell script's children included), and whatever of the group is still alive when
// the program ends is killed too, so no stray process keeps running or keeps the log open.
#pragma once

#include <string>
#include <utility>
#include <vector>

namespace gcray::io {

struct SubprocessOptions {
    std::string working_dir; // empty: the caller's current directory
    double timeout_s = 0.0;  // wall-clock limit; <= 0: none
    // stdout and stderr both go here, appended, each run framed by a "[gcray] $ <command>" line
    // and a "[gcray] <outcome>" line. Empty: the output is discarded.
    std::string log_path;
    // Set (or override) in the child's environment; the rest is inherited.
    std::vector<std::pair<std::string, std::string>> env;
    // After a timeout, SIGTERM goes to the group first, then SIGKILL after this grace period.
    double kill_grace_s = 0.5;
};

enum class ExitKind {
    exited,          // ended by itself; exit_code says how
    signaled,        // ended by a signal it did not ask for (a crash, or killed by someone else)
    timed_out,       // ran past timeout_s and was killed with its process group
    failed_to_start, // not found, not executable, or the log/working dir unusable
};

struct SubprocessResult {
    ExitKind kind = ExitKind::failed_to_start;
    int exit_code = -1;  // for exited
    int signal = 0;      // for signaled
    double wall_s = 0.0; // from start to reaping
    std::string error;   // for failed_to_start: what went wrong, naming the program or file

    bool ok() const { return kind == ExitKind::exited && exit_code == 0; }
    // One line, e.g. "exit code 3", "killed by signal 11 (Segmentation fault)",
    // "timed out after 5 s", "could not start 'colmap': not found on PATH".
    std::string describe() const;
};

// Runs `program` with `args` (argv[1...]) and waits for it. A program name without '/' is looked
// up on PATH; one with '/' is taken relative to the caller's current directory (not working_dir).
// Never throws for anything the program does; throws InvalidArgument only for an empty program
// name or a negative grace period.
SubprocessResult run_subprocess(const std::string& program, const std::vector<std::string>& args,
                                const SubprocessOptions& options = {});

// The absolute path of an executable `program` as run_subprocess would find it; empty if none.
std::string find_executable(const std::string& program);

} // namespace gcray::io
