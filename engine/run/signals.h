// The signals that stop a study as `shearstudy run` takes them, in one process and on every MPI rank: SIGINT,
// SIGTERM and SIGUSR1 set a flag (running runs checkpoint and are marked interrupted, no new run starts) and a
// second of them exits the process at once with _exit(130); SIGHUP and SIGPIPE set the same flag, never exit.
#pragma once

#include <signal.h>

#include <array>
#include <atomic>
#include <cstddef>

namespace shearstudy {

// Which process takes the signals, and whether the handler says so on stderr.
enum class StopSignalSet {
  one_process,  // the handler prints what happens next
  mpi_rank,     // silent: rank 0 says it once for the whole job (SIGUSR1 is the one signal mpirun forwards
                // without killing the ranks a second later)
};

// Installs the handler for its lifetime and restores the previous ones after. SIGUSR1 is Slurm's warning before
// the time limit; SIGHUP comes when the terminal closes (twice: from the kernel and from the shell), and is left
// ignored when it was ignored at start (nohup). SIGPIPE comes with each write to a pipe nobody reads (`run ...
// 2>&1 | head -1`): the first stops the study, the next ones (every later line of progress) do nothing more. (Under `run --serve`
// the web library ignores SIGPIPE for the whole process; the progress display then sees the closed pipe as
// EPIPE and stops the study the same way.) Also ignores SIGXFSZ: a file size limit (ulimit -f) would otherwise
// kill the process at the write that crosses it; ignored, the write fails with EFBIG, and the store reports it
// and stops the study like any other store error.
class StopSignals {
 public:
  explicit StopSignals(StopSignalSet set);
  ~StopSignals();
  StopSignals(const StopSignals&) = delete;
  StopSignals& operator=(const StopSignals&) = delete;

  // Set by the first signal; cleared at construction.
  std::atomic<bool>& stop_requested();

 private:
  static constexpr std::size_t kHandled = 6;  // SIGINT, SIGTERM, SIGUSR1, SIGHUP, SIGPIPE, SIGXFSZ
  std::array<bool, kHandled> installed_{};
  std::array<struct sigaction, kHandled> previous_{};
};

}  // namespace shearstudy
