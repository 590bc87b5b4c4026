#pragma once
// SIGINT/SIGTERM handling: long loops poll `interrupt_requested()`, write a checkpoint and exit
// with 128 + signal number.
namespace tiltdem {

/// Installs the SIGINT/SIGTERM handlers, then unblocks both signals (a signal that came while
/// they were blocked is delivered now).
void install_interrupt_handlers();
bool interrupt_requested();
/// The signal that was received (SIGINT or SIGTERM), 0 if none.
int interrupt_signal();
/// For tests: request an interrupt as if the signal had arrived.
void request_interrupt(int sig);
void clear_interrupt();

}  // namespace tiltdem
