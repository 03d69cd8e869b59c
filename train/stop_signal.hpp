// SIGINT / SIGTERM as a request to stop (DESIGN.md section 6): the handler only sets a flag; the
// training loop checks it between steps (and inside validation), writes a checkpoint and exits,
// so a job stopped by a scheduler or a session's end loses nothing but the current step.
#pragma once

namespace gcray::train {

// Installs the handlers (idempotent). A second signal while stopping restores the default
// action, so pressing Ctrl-C twice still kills a stuck process.
void install_stop_handlers();
bool stop_requested();
int stop_signal_number();  // the signal received, 0 if none
void clear_stop_request(); // tests

} // namespace gcray::train
