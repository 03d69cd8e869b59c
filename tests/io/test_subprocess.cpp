// run_subprocess: exit codes, signals, timeouts that end the whole process group, programs that
// cannot start, captured output, working directory and environment. Uses /bin/sh only.
#include "io/subprocess.hpp"

#include "io_test_support.hpp"
#include "runtime/error.hpp"

#include <gtest/gtest.h>

#include <signal.h>

#include <chrono>
#include <filesystem>
#include <thread>

namespace gcray::io {
namespace {

using testing::read_text;
using testing::ScratchDir;

SubprocessResult sh(const std::string& script, const SubprocessOptions& options = {}) {
    return run_subprocess("sh", {"-c", script}, options);
}

TEST(Subprocess, ReportsExitCodes) {
    const SubprocessResult zero = sh("exit 0");
    EXPECT_EQ(zero.kind, ExitKind::exited);
    EXPECT_EQ(zero.exit_code, 0);
    EXPECT_TRUE(zero.ok());

    const SubprocessResult three = sh("exit 3");
    EXPECT_EQ(three.kind, ExitKind::exited);
    EXPECT_EQ(three.exit_code, 3);
    EXPECT_FALSE(three.ok());
    EXPECT_EQ(three.describe(), "exit code 3");
}

TEST(Subprocess, ReportsSignals) {
    const SubprocessResult r = sh("kill -SEGV $$");
    EXPECT_EQ(r.kind, ExitKind::signaled);
    EXPECT_EQ(r.signal, SIGSEGV);
    EXPECT_FALSE(r.ok());
    EXPECT_NE(r.describe().find("signal 11"), std::string::npos) << r.describe();
}

// The child of the shell must die too: if it survived, it would keep writing "alive" into the
// "survivor-42" into the log after we return (the command line says $((6 * 7)), not 42); and the
// call must return at the deadline, not when `sleep 100` ends. The upper bound is loose on
// purpose (a shared, loaded machine must not fail it); it only separates "killed" from "waited".
TEST(Subprocess, TimeoutKillsTheProcessGroup) {
    ScratchDir dir;
    SubprocessOptions options;
    options.timeout_s = 0.5;
    options.log_path = dir.file("log.txt");
    const auto t0 = std::chrono::steady_clock::now();
    const SubprocessResult r = sh("(sleep 1; echo survivor-$((6 * 7))) & sleep 100", options);
    const double elapsed =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    EXPECT_EQ(r.kind, ExitKind::timed_out);
    EXPECT_FALSE(r.ok());
    EXPECT_GE(elapsed, 0.5);
    EXPECT_LT(elapsed, 30.0);
    std::this_thread::sleep_for(std::chrono::milliseconds(1200));
    const std::string log = read_text(options.log_path);
    EXPECT_EQ(log.find("survivor-42"), std::string::npos) << log;
    EXPECT_NE(log.find("timed out"), std::string::npos) << log;
}

// A program that ignores SIGTERM still ends: SIGKILL follows after the grace period.
TEST(Subprocess, TimeoutEscalatesToSigkill) {
    SubprocessOptions options;
    options.timeout_s = 0.2;
    options.kill_grace_s = 0.2;
    const auto t0 = std::chrono::steady_clock::now();
    const SubprocessResult r = sh("trap '' TERM; while :; do sleep 0.05; done", options);
    const double elapsed =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    EXPECT_EQ(r.kind, ExitKind::timed_out);
    EXPECT_LT(elapsed, 30.0); // the loop never ends by itself: only SIGKILL stops it
}

TEST(Subprocess, MissingExecutableIsReported) {
    const SubprocessResult on_path = run_subprocess("gcray-no-such-program-xyz", {});
    EXPECT_EQ(on_path.kind, ExitKind::failed_to_start);
    EXPECT_NE(on_path.describe().find("gcray-no-such-program-xyz"), std::string::npos);
    EXPECT_NE(on_path.describe().find("not found on PATH"), std::string::npos);

    const SubprocessResult by_path = run_subprocess("/nonexistent/dir/prog", {});
    EXPECT_EQ(by_path.kind, ExitKind::failed_to_start);
    EXPECT_NE(by_path.describe().find("/nonexistent/dir/prog"), std::string::npos);

    // A file that exists but is not executable cannot start either.
    ScratchDir dir;
    testing::write_text(dir.file("plain.txt"), "echo hi\n");
    EXPECT_EQ(run_subprocess(dir.file("plain.txt"), {}).kind, ExitKind::failed_to_start);
    EXPECT_EQ(find_executable(dir.file("plain.txt")), "");
    EXPECT_EQ(find_executable("sh").front(), '/');
}

TEST(Subprocess, CapturesStdoutAndStderrInTheLog) {
    ScratchDir dir;
    SubprocessOptions options;
    options.log_path = dir.file("log.txt");
    const SubprocessResult r = run_subprocess(
        "sh", {"-c", "echo to-stdout; echo to-stderr >&2; printf '%s\\n' \"$1\"", "sh", "a b"},
        options);
    ASSERT_TRUE(r.ok()) << r.describe();
    const std::string log = read_text(options.log_path);
    EXPECT_NE(log.find("to-stdout\n"), std::string::npos) << log;
    EXPECT_NE(log.find("to-stderr\n"), std::string::npos) << log;
    EXPECT_NE(log.find("\na b\n"), std::string::npos) << log; // an argument with a space intact
    EXPECT_NE(log.find("[gcray] $ sh -c"), std::string::npos) << log;
    EXPECT_NE(log.find("[gcray] exit code 0"), std::string::npos) << log;

    // A second run appends.
    ASSERT_TRUE(sh("echo second-run", options).ok());
    const std::string both = read_text(options.log_path);
    EXPECT_NE(both.find("to-stdout"), std::string::npos);
    EXPECT_NE(both.find("second-run"), std::string::npos);
}

TEST(Subprocess, WorkingDirAndEnvironment) {
    ScratchDir dir;
    SubprocessOptions options;
    options.working_dir = dir.str();
    options.env = {{"GCRAY_TEST_VAR", "value-42"}};
    options.log_path = dir.file("log.txt");
    ASSERT_TRUE(sh("pwd > here.txt; echo \"$GCRAY_TEST_VAR\" > var.txt", options).ok());
    EXPECT_EQ(read_text(dir.file("var.txt")), "value-42\n");
    EXPECT_EQ(std::filesystem::equivalent(
                  dir.str(), std::filesystem::path(
                                 read_text(dir.file("here.txt"))
                                     .substr(0, read_text(dir.file("here.txt")).size() - 1))),
              true);

    SubprocessOptions missing;
    missing.working_dir = dir.file("no-such-dir");
    const SubprocessResult r = sh("true", missing);
    EXPECT_EQ(r.kind, ExitKind::failed_to_start);
    EXPECT_NE(r.describe().find("no-such-dir"), std::string::npos);
}

TEST(Subprocess, UnwritableLogIsAStartFailure) {
    SubprocessOptions options;
    options.log_path = "/nonexistent/dir/log.txt";
    const SubprocessResult r = sh("true", options);
    EXPECT_EQ(r.kind, ExitKind::failed_to_start);
    EXPECT_NE(r.describe().find("/nonexistent/dir/log.txt"), std::string::npos);
}

TEST(Subprocess, BadArgumentsThrow) {
    EXPECT_THROW(run_subprocess("", {}), InvalidArgument);
    SubprocessOptions options;
    options.kill_grace_s = -1.0;
    EXPECT_THROW(run_subprocess("true", {}, options), InvalidArgument);
}

} // namespace
} // namespace gcray::io
