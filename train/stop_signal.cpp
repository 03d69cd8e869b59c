// The stop flag set by SIGINT / SIGTERM (stop_signal.hpp).
#include "train/stop_signal.hpp"

#include <csignal>

namespace gcray::train {

namespace {

volatile std::sig_atomic_t g_signal = 0;

extern "C" void on_stop_signal(int sig) {
    if (g_signal != 0)
        std::signal(sig, SIG_DFL); // the next one terminates
    g_signal = sig;
}

} // namespace

void install_stop_handlers() {
    std::signal(SIGINT, on_stop_signal);
    std::signal(SIGTERM, on_stop_signal);
    // A run piped through `tee` (scripts/long-run.sh) must outlive the pipe: when a session's end
    // stops the pipeline, a write to the closed pipe would otherwise kill it by SIGPIPE before
    // its SIGTERM checkpoint. Ignored, the write fails, and the log files and checkpoints go on.
    std::signal(SIGPIPE, SIG_IGN);
}

bool stop_requested() {
    return g_signal != 0;
}
int stop_signal_number() {
    return static_cast<int>(g_signal);
}
void clear_stop_request() {
    g_signal = 0;
}

} // namespace gcray::train
