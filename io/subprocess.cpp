// run_subprocess: posix_spawn into a new process group, then poll waitid without reaping, so the
// group can still be signalled safely (a zombie leader keeps its pid, hence the group id, from
// being reused) until every member has been killed.
#include "io/subprocess.hpp"

#include "runtime/error.hpp"

#include <fcntl.h>
#include <signal.h>
#include <spawn.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <sstream>
#include <thread>

extern char** environ;

namespace gcray::io {
namespace {

using Clock = std::chrono::steady_clock;

double seconds_since(Clock::time_point start) {
    return std::chrono::duration<double>(Clock::now() - start).count();
}

bool is_executable_file(const std::string& path) {
    struct stat st {};
    return ::stat(path.c_str(), &st) == 0 && S_ISREG(st.st_mode) &&
           ::access(path.c_str(), X_OK) == 0;
}

std::string format_seconds(double s) {
    std::ostringstream out;
    out.precision(3);
    out << s;
    return out.str();
}

// Shell-like quoting for the log's command line, so it can be pasted back into a shell.
std::string quoted(const std::string& word) {
    if (!word.empty() && word.find_first_of(" \t\n'\"\\$`*?;&|<>()") == std::string::npos)
        return word;
    std::string q = "'";
    for (char c : word)
        q += (c == '\'') ? std::string("'\\''") : std::string(1, c);
    return q + "'";
}

void append_to_fd(int fd, const std::string& text) {
    size_t done = 0;
    while (done < text.size()) {
        const ssize_t n = ::write(fd, text.data() + done, text.size() - done);
        if (n < 0 && errno == EINTR)
            continue;
        if (n <= 0)
            return; // the log is best effort; the outcome is still returned
        done += static_cast<size_t>(n);
    }
}

// The parent's environment with `overrides` set; keeps the strings alive for posix_spawn.
std::vector<std::string>
child_environment(const std::vector<std::pair<std::string, std::string>>& overrides) {
    std::vector<std::string> env;
    for (char** e = environ; e != nullptr && *e != nullptr; ++e) {
        const std::string entry(*e);
        const std::string key = entry.substr(0, entry.find('='));
        bool overridden = false;
        for (const auto& kv : overrides)
            overridden = overridden || kv.first == key;
        if (!overridden)
            env.push_back(entry);
    }
    for (const auto& kv : overrides)
        env.push_back(kv.first + "=" + kv.second);
    return env;
}

std::vector<char*> pointers(std::vector<std::string>& strings) {
    std::vector<char*> p;
    for (auto& s : strings)
        p.push_back(s.data());
    p.push_back(nullptr);
    return p;
}

SubprocessResult start_failure(const std::string& program, const std::string& why) {
    SubprocessResult r;
    r.kind = ExitKind::failed_to_start;
    r.error = "could not start '" + program + "': " + why;
    return r;
}

// RAII for the spawn attribute objects and the parent's copy of the log descriptor.
struct SpawnSetup {
    posix_spawn_file_actions_t actions{};
    posix_spawnattr_t attr{};
    int log_fd = -1;
    SpawnSetup() {
        posix_spawn_file_actions_init(&actions);
        posix_spawnattr_init(&attr);
    }
    ~SpawnSetup() {
        posix_spawn_file_actions_destroy(&actions);
        posix_spawnattr_destroy(&attr);
        if (log_fd >= 0)
            ::close(log_fd);
    }
    SpawnSetup(const SpawnSetup&) = delete;
    SpawnSetup& operator=(const SpawnSetup&) = delete;
};

} // namespace

std::string SubprocessResult::describe() const {
    switch (kind) {
    case ExitKind::exited:
        return "exit code " + std::to_string(exit_code);
    case ExitKind::signaled: {
        const char* name = ::strsignal(signal);
        return "killed by signal " + std::to_string(signal) + " (" + (name ? name : "?") + ")";
    }
    case ExitKind::timed_out:
        return "timed out after " + format_seconds(wall_s) + " s";
    case ExitKind::failed_to_start:
        return error;
    }
    return "unknown outcome";
}

std::string find_executable(const std::string& program) {
    if (program.empty())
        return {};
    if (program.find('/') != std::string::npos) {
        std::error_code ec;
        const std::string abs = std::filesystem::absolute(program, ec).string();
        return (!ec && is_executable_file(abs)) ? abs : std::string();
    }
    const char* path_env = std::getenv("PATH");
    const std::string path = path_env ? path_env : "/usr/local/bin:/usr/bin:/bin";
    size_t begin = 0;
    while (begin <= path.size()) {
        size_t end = path.find(':', begin);
        if (end == std::string::npos)
            end = path.size();
        std::string dir = path.substr(begin, end - begin);
        if (dir.empty())
            dir = "."; // an empty PATH entry means the current directory
        const std::string candidate = dir + "/" + program;
        if (is_executable_file(candidate)) {
            std::error_code ec;
            const std::string abs = std::filesystem::absolute(candidate, ec).string();
            return ec ? candidate : abs;
        }
        begin = end + 1;
    }
    return {};
}

SubprocessResult run_subprocess(const std::string& program, const std::vector<std::string>& args,
                                const SubprocessOptions& options) {
    if (program.empty())
        throw InvalidArgument("run_subprocess: empty program name");
    if (!(options.kill_grace_s >= 0.0))
        throw InvalidArgument("run_subprocess: kill_grace_s must be >= 0, got " +
                              std::to_string(options.kill_grace_s));

    const std::string path = find_executable(program);
    if (path.empty())
        return start_failure(program, program.find('/') == std::string::npos
                                          ? "not found on PATH"
                                          : "no such executable file");
    if (!options.working_dir.empty() && !std::filesystem::is_directory(options.working_dir))
        return start_failure(program,
                             "working directory '" + options.working_dir + "' does not exist");

    SpawnSetup setup;
    if (!options.log_path.empty()) {
        setup.log_fd =
            ::open(options.log_path.c_str(), O_WRONLY | O_CREAT | O_APPEND | O_CLOEXEC, 0644);
        if (setup.log_fd < 0)
            return start_failure(program, "cannot open log file '" + options.log_path +
                                              "': " + std::strerror(errno));
        std::string line = "[gcray] $ " + quoted(program);
        for (const auto& a : args)
            line += " " + quoted(a);
        append_to_fd(setup.log_fd, line + "\n");
        posix_spawn_file_actions_adddup2(&setup.actions, setup.log_fd, STDOUT_FILENO);
        posix_spawn_file_actions_adddup2(&setup.actions, setup.log_fd, STDERR_FILENO);
    } else {
        posix_spawn_file_actions_addopen(&setup.actions, STDOUT_FILENO, "/dev/null", O_WRONLY, 0);
        posix_spawn_file_actions_addopen(&setup.actions, STDERR_FILENO, "/dev/null", O_WRONLY, 0);
    }
    posix_spawn_file_actions_addopen(&setup.actions, STDIN_FILENO, "/dev/null", O_RDONLY, 0);
    if (!options.working_dir.empty())
        posix_spawn_file_actions_addchdir_np(&setup.actions, options.working_dir.c_str());

    // Own process group (pgid = pid); default dispositions and an empty mask, whatever the
    // caller has ignored or blocked (an ignored SIGPIPE or SIGTERM would otherwise be inherited).
    sigset_t empty_mask, defaults;
    sigemptyset(&empty_mask);
    sigemptyset(&defaults);
    for (int s : {SIGPIPE, SIGTERM, SIGINT, SIGHUP, SIGQUIT, SIGCHLD})
        sigaddset(&defaults, s);
    posix_spawnattr_setflags(
        &setup.attr,
        static_cast<short>(POSIX_SPAWN_SETPGROUP | POSIX_SPAWN_SETSIGMASK | POSIX_SPAWN_SETSIGDEF));
    posix_spawnattr_setpgroup(&setup.attr, 0);
    posix_spawnattr_setsigmask(&setup.attr, &empty_mask);
    posix_spawnattr_setsigdefault(&setup.attr, &defaults);

    std::vector<std::string> argv_strings{path};
    argv_strings.insert(argv_strings.end(), args.begin(), args.end());
    std::vector<std::string> env_strings = child_environment(options.env);
    std::vector<char*> argv = pointers(argv_strings);
    std::vector<char*> envp = pointers(env_strings);

    const Clock::time_point start = Clock::now();
    pid_t pid = -1;
    const int spawn_err =
        ::posix_spawn(&pid, path.c_str(), &setup.actions, &setup.attr, argv.data(), envp.data());
    if (spawn_err != 0) {
        SubprocessResult r = start_failure(program, std::strerror(spawn_err));
        if (setup.log_fd >= 0)
            append_to_fd(setup.log_fd, "[gcray] " + r.describe() + "\n");
        return r;
    }

    bool timed_out = false;
    bool sent_kill = false;
    double term_at = 0.0;
    for (;;) {
        siginfo_t info{};
        const int w = ::waitid(P_PID, static_cast<id_t>(pid), &info, WEXITED | WNOHANG | WNOWAIT);
        if (w == 0 && info.si_pid == pid)
            break; // ended; still a zombie, so the group id stays ours
        if (w != 0 && errno != EINTR)
            break; // cannot happen unless someone else reaps our children; waitpid reports it
        const double now = seconds_since(start);
        if (!timed_out && options.timeout_s > 0.0 && now >= options.timeout_s) {
            timed_out = true;
            term_at = now;
            ::kill(-pid, SIGTERM);
        }
        if (timed_out && !sent_kill && now - term_at >= options.kill_grace_s) {
            sent_kill = true;
            ::kill(-pid, SIGKILL);
        }
        // Short sleeps at first (quick programs return quickly), then at most 20 ms.
        const double nap = std::min(0.02, 0.001 + now / 20.0);
        std::this_thread::sleep_for(std::chrono::duration<double>(nap));
    }
    // Whatever the program left running in its group goes with it.
    ::kill(-pid, SIGKILL);

    SubprocessResult r;
    int status = 0;
    pid_t reaped = -1;
    do {
        reaped = ::waitpid(pid, &status, 0);
    } while (reaped < 0 && errno == EINTR);
    r.wall_s = seconds_since(start);
    if (reaped != pid) {
        r.kind = ExitKind::failed_to_start;
        r.error = "lost track of '" + program + "': waitpid failed: " + std::strerror(errno);
    } else if (timed_out) {
        r.kind = ExitKind::timed_out;
    } else if (WIFEXITED(status)) {
        r.kind = ExitKind::exited;
        r.exit_code = WEXITSTATUS(status);
    } else {
        r.kind = ExitKind::signaled;
        r.signal = WIFSIGNALED(status) ? WTERMSIG(status) : 0;
    }
    if (setup.log_fd >= 0) {
        std::string line = "[gcray] " + r.describe();
        if (timed_out)
            line += " (limit " + format_seconds(options.timeout_s) + " s; process group killed)";
        append_to_fd(setup.log_fd, line + "\n");
    }
    return r;
}

} // namespace gcray::io
