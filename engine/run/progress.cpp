// The progress display of a study session; see progress.h.
#include "engine/run/progress.h"

#include <sys/ioctl.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <cstdio>

#include <fmt/format.h>

#include "engine/run/clock.h"
#include "engine/store/store.h"
#include "engine/study/study.h"
#include "engine/study/study_text.h"

namespace shearstudy {

ProgressMode progress_mode_of_stderr(bool quiet) {
  if (quiet) return ProgressMode::quiet;
  return ::isatty(STDERR_FILENO) ? ProgressMode::live : ProgressMode::lines;
}

Progress::Progress(ProgressMode mode, const std::vector<std::string>& labels, const std::vector<RunSpec>& runs,
                   std::size_t total, std::size_t finished, std::atomic<bool>* stop)
    : mode_(mode), labels_(labels), runs_(runs), total_(total), finished_(finished), state_(runs.size()),
      stop_(stop) {
  for (std::size_t i = 0; i < runs.size(); ++i) state_[i].cost = estimated_cost(runs[i]);
}

Progress::~Progress() { stop_display(); }

void Progress::queue(std::size_t index) {
  std::lock_guard lock(mutex_);
  state_[index].queued = true;
}

void Progress::start_display() {
  if (mode_ != ProgressMode::live) return;
  {
    std::lock_guard lock(mutex_);  // snapshot() reads it from the web server's thread
    start_ = std::chrono::steady_clock::now();
  }
  display_ = std::jthread([this](std::stop_token stop) {
    std::unique_lock lock(mutex_);
    while (!stop.stop_requested()) {
      draw_live_line();
      wake_.wait_for(lock, std::chrono::milliseconds(500), [&] { return stop.stop_requested(); });
    }
  });
}

void Progress::stop_display() {
  if (!display_.joinable()) return;
  display_.request_stop();
  wake_.notify_all();
  display_.join();
  std::lock_guard lock(mutex_);
  clear_live_line();
}

void Progress::started(std::size_t index, double strain) {
  std::lock_guard lock(mutex_);
  RunState& s = state_[index];
  s.running = true;
  s.start_strain = s.strain = strain;
  s.samples = {};
}

void Progress::update(std::size_t index, double strain, double steady) {
  std::lock_guard lock(mutex_);
  state_[index].strain = strain;
  state_[index].steady = steady;
}

void Progress::keep_samples() {
  std::lock_guard lock(mutex_);
  keep_samples_ = true;
}

void Progress::samples(std::size_t index, std::span<const Sample> so_far) {
  {
    std::lock_guard lock(mutex_);
    if (!keep_samples_ || !state_[index].running) return;
  }
  std::vector<Sample> kept = downsample(so_far, kMaxSamplesPerRun);  // outside the lock: the display waits for it
  std::lock_guard lock(mutex_);
  if (state_[index].running) state_[index].samples = std::move(kept);
}

std::vector<Sample> Progress::samples_of(std::size_t index) {
  std::lock_guard lock(mutex_);
  return state_.at(index).running ? state_[index].samples : std::vector<Sample>{};
}

void Progress::ended(std::size_t index, double strain, bool finished, bool numbered, const std::string& line) {
  std::lock_guard lock(mutex_);
  RunState& s = state_[index];
  s.running = false;
  s.samples = {};
  s.queued = false;
  s.strain = strain;
  s.ended = true;
  if (finished) ++finished_;
  print_line(numbered ? fmt::format("[{}/{}] {}", finished_, total_, line) : line);
}

void Progress::note(const std::string& line) {
  std::lock_guard lock(mutex_);
  print_line(line);
}

Progress::Snapshot Progress::snapshot() {
  std::lock_guard lock(mutex_);
  Snapshot view;
  view.elapsed_s = seconds_since(start_);
  count_work(view.done, view.left);
  for (const RunState& s : state_) view.runs.push_back({s.strain, s.steady, s.running});
  return view;
}

void Progress::print_line(const std::string& line) {
  if (mode_ == ProgressMode::quiet) return;
  clear_live_line();
  write_stderr(fmt::format("{} {}\n", timestamp(), line));
  if (mode_ == ProgressMode::live) draw_live_line();
}

// fwrite, not fmt::print, which throws when the write fails: here on a study's threads and the display's.
void Progress::write_stderr(const std::string& text) {
  errno = 0;
  const bool written = std::fwrite(text.data(), 1, text.size(), stderr) == text.size() && std::fflush(stderr) == 0;
  if (!written && errno == EPIPE && stop_) stop_->store(true);
}

void Progress::clear_live_line() {
  if (mode_ != ProgressMode::live || !drawn_) return;
  write_stderr("\r\033[K");
  drawn_ = false;
}

// The ETA divides the estimated work left by the rate of work done in this session. Work is counted in
// particle-steps to max_strain, so the ETA is an upper bound as long as the rate holds: runs that reach steady
// state stop sooner.
void Progress::count_work(double& done, double& left) const {
  for (std::size_t i = 0; i < state_.size(); ++i) {
    const RunState& s = state_[i];
    const double max_strain = runs_[i].steady.max_strain;
    if (s.running || s.ended) done += s.cost * std::max(0.0, s.strain - s.start_strain) / max_strain;
    if (s.running || (s.queued && !s.ended)) left += s.cost * std::max(0.0, 1.0 - s.strain / max_strain);
  }
}

std::string Progress::eta() const {
  double done = 0, left = 0;
  count_work(done, left);
  const double elapsed = seconds_since(start_);
  if (done <= 0 || elapsed <= 0) return "ETA ?";
  return "ETA <" + duration_text(std::ceil(left / (done / elapsed)));
}

void Progress::draw_live_line() {
  // The ETA first: the line is cut at the terminal's width.
  std::string line = fmt::format("[{}/{} runs, {}]", finished_, total_, eta());
  for (std::size_t i = 0; i < state_.size(); ++i) {
    const RunState& s = state_[i];
    if (!s.running) continue;
    line += fmt::format(" {}: strain {:.1f}/{}, {:.0f}% to steady;", labels_[i], s.strain,
                        short_number(runs_[i].steady.max_strain), 100 * s.steady);
  }
  if (line.back() == ';') line.pop_back();
  winsize size{};
  const std::size_t columns = ::ioctl(STDERR_FILENO, TIOCGWINSZ, &size) == 0 && size.ws_col > 0 ? size.ws_col : 80;
  // A line wider than the terminal wraps, and \r would then redraw only its last part.
  if (line.size() >= columns) line = line.substr(0, columns - 2) + "~";
  write_stderr("\r\033[K" + line);
  drawn_ = true;
}

double steady_state_progress(const SteadyStateAssessment& assessment, const SteadyStateSettings& settings,
                             double strain) {
  if (assessment.converged) return 1.0;
  double progress = strain / settings.min_strain;
  const double window_needed = std::max(strain / 2.0, settings.min_strain / 2.0);
  progress = std::min(progress, (strain - assessment.cut_strain) / window_needed);
  if (assessment.estimates.size() == kQuantityCount)
    for (Quantity q : kKeyQuantities) {
      const Estimate& e = assessment.estimates[static_cast<std::size_t>(q)];
      progress = std::min(progress, e.n_eff / settings.min_independent_samples);
      if (e.standard_error > 0) progress = std::min(progress, settings.target_relative_error * std::abs(e.mean) /
                                                                  e.standard_error);
    }
  else
    progress = 0.0;
  // Not converged: some condition (the halves, a family scale) still fails even when each ratio is met.
  if (!std::isfinite(progress)) return 0.0;
  return std::clamp(progress, 0.0, 0.99);
}

}  // namespace shearstudy
