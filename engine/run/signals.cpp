// The stop signals; see signals.h. The handlers only touch lock-free atomics and write(2), which are
// async-signal-safe.
#include "engine/run/signals.h"

#include <unistd.h>

#include <cerrno>

#include "engine/run/run_options.h"

namespace shearstudy {

namespace {

// The order of StopSignals::previous_.
constexpr std::array<int, 6> kHandledSignals{SIGINT, SIGTERM, SIGUSR1, SIGHUP, SIGPIPE, SIGXFSZ};

std::atomic<bool> g_stop_requested{false};
std::atomic<int> g_signals_received{0};
std::atomic<bool> g_lost_reader_announced{false};
std::atomic<bool> g_announce{true};
static_assert(std::atomic<bool>::is_always_lock_free && std::atomic<int>::is_always_lock_free);

// write(2) sets errno when it fails: the interrupted code may be about to read its own.
void announce(const char* message, std::size_t size) {
  if (!g_announce.load()) return;
  const int saved_errno = errno;
  [[maybe_unused]] const ssize_t written = ::write(STDERR_FILENO, message, size);
  errno = saved_errno;
}

extern "C" void on_stop_signal(int) {
  if (g_signals_received.fetch_add(1) > 0) _exit(exit_status::interrupted);
  g_stop_requested.store(true);
  constexpr char message[] =
      "\nshearstudy: stopping: running runs checkpoint and are marked interrupted (again to exit at once)\n";
  announce(message, sizeof message - 1);
}

// SIGHUP and SIGPIPE stop the study and never exit at once: a closed terminal sends SIGHUP twice (the kernel to
// the foreground job, then the shell to each of its jobs), and a closed pipe raises SIGPIPE at every later
// write. Said once: when stderr is the closed pipe, this write raises SIGPIPE again, which must not loop.
extern "C" void on_lost_reader(int number) {
  g_stop_requested.store(true);
  if (g_lost_reader_announced.exchange(true)) return;
  constexpr char hangup[] =
      "\nshearstudy: the terminal hung up (SIGHUP): stopping: running runs checkpoint and are marked interrupted\n";
  constexpr char pipe[] =
      "\nshearstudy: output closed (SIGPIPE): stopping: running runs checkpoint and are marked interrupted\n";
  if (number == SIGHUP) announce(hangup, sizeof hangup - 1);
  else announce(pipe, sizeof pipe - 1);
}

}  // namespace

StopSignals::StopSignals(StopSignalSet set) {
  g_stop_requested.store(false);
  g_signals_received.store(0);
  g_lost_reader_announced.store(false);
  g_announce.store(set == StopSignalSet::one_process);
  struct sigaction stop {};
  stop.sa_handler = on_stop_signal;
  sigemptyset(&stop.sa_mask);
  stop.sa_flags = SA_RESTART;  // SQLite's and the display's system calls carry on after the handler
  struct sigaction lost_reader = stop;
  lost_reader.sa_handler = on_lost_reader;
  struct sigaction ignore {};
  ignore.sa_handler = SIG_IGN;
  sigemptyset(&ignore.sa_mask);
  static_assert(kHandledSignals.size() == kHandled);
  for (std::size_t i = 0; i < kHandled; ++i) {
    const int number = kHandledSignals[i];
    if (number == SIGHUP && sigaction(SIGHUP, nullptr, &previous_[i]) == 0 && previous_[i].sa_handler == SIG_IGN)
      continue;  // nohup: the study outlives its terminal
    const struct sigaction& action =
        number == SIGHUP || number == SIGPIPE ? lost_reader : number == SIGXFSZ ? ignore : stop;
    installed_[i] = sigaction(number, &action, &previous_[i]) == 0;
  }
}

StopSignals::~StopSignals() {
  for (std::size_t i = 0; i < kHandled; ++i)
    if (installed_[i]) sigaction(kHandledSignals[i], &previous_[i], nullptr);
}

std::atomic<bool>& StopSignals::stop_requested() { return g_stop_requested; }

}  // namespace shearstudy
