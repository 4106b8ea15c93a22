// What a study session shows while it runs: a live line on a terminal (runs in progress, strain, how far each
// is from steady state, an ETA), or timestamped lines otherwise, or nothing but the summary with --quiet.
// Every method may be called from any thread.
#pragma once

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstddef>
#include <mutex>
#include <span>
#include <string>
#include <thread>
#include <vector>

#include "engine/study/run_spec.h"
#include "engine/run/statistics.h"

namespace shearstudy {

enum class ProgressMode { live, lines, quiet };

// live if stderr is a terminal, lines if not, quiet with --quiet.
ProgressMode progress_mode_of_stderr(bool quiet);

class Progress {
 public:
  // `labels` and `runs` (the study's) outlive the Progress; `finished` of `total` runs ended before. A write
  // that fails never throws: when stderr is a pipe nobody reads (EPIPE), `stop` (the session's stop flag, if
  // given) is set as SIGPIPE sets it; any other failure (a full disk, a hung-up terminal) leaves the study
  // running, and main() reports the failed stream at the end.
  Progress(ProgressMode mode, const std::vector<std::string>& labels, const std::vector<RunSpec>& runs,
           std::size_t total, std::size_t finished, std::atomic<bool>* stop = nullptr);
  ~Progress();
  Progress(const Progress&) = delete;
  Progress& operator=(const Progress&) = delete;

  // A run this session will work on: its cost counts in the ETA.
  void queue(std::size_t index);
  // The live line, redrawn twice a second until stop_display(); nothing in the other modes.
  void start_display();
  void stop_display();

  void started(std::size_t index, double strain);
  void update(std::size_t index, double strain, double steady);
  // A running run's samples so far, kept (thinned as the store thins them) only after keep_samples(): the web page
  // of `run --serve` draws them up to the strain the run has reached. The one-process transport reports them;
  // under MPI they stay on the ranks.
  void keep_samples();
  void samples(std::size_t index, std::span<const Sample> so_far);
  // The kept samples of a running run: empty when it is not running or none were reported.
  std::vector<Sample> samples_of(std::size_t index);
  // A run that will not be worked on again in this session; `line` says how it ended, after "[F/T] " (the
  // runs finished so far, this one included if `finished`) unless `numbered` is false.
  void ended(std::size_t index, double strain, bool finished, bool numbered, const std::string& line);
  void note(const std::string& line);

  // What the web page of `run --serve` shows (engine/web): each run's strain and steady-state progress, and the
  // session's work done and left in particle-steps as the ETA counts them, since the session started.
  struct RunView {
    double strain = 0, steady = 0;
    bool running = false;
  };
  struct Snapshot {
    double elapsed_s = 0, done = 0, left = 0;
    std::vector<RunView> runs;  // by run index
  };
  Snapshot snapshot();

 private:
  struct RunState {
    double cost = 0;  // estimated particle-steps to max_strain
    double start_strain = 0, strain = 0, steady = 0;
    bool queued = false, running = false, ended = false;
    std::vector<Sample> samples;  // with keep_samples(), while it runs
  };

  void print_line(const std::string& line);
  void write_stderr(const std::string& text);
  void clear_live_line();
  std::string eta() const;
  void count_work(double& done, double& left) const;
  void draw_live_line();

  const ProgressMode mode_;
  const std::vector<std::string>& labels_;
  const std::vector<RunSpec>& runs_;
  const std::size_t total_;
  std::size_t finished_;
  std::vector<RunState> state_;
  std::chrono::steady_clock::time_point start_ = std::chrono::steady_clock::now();
  bool drawn_ = false;
  std::atomic<bool>* stop_;
  bool keep_samples_ = false;
  std::mutex mutex_;
  std::condition_variable_any wake_;
  std::jthread display_;
};

// How far a running run is from passing the stopping rule, in [0, 1] (1 once it has): the least complete of
// strain / min_strain, steady window / its required length, and, over the key quantities, n_eff / min_samples
// and target / relative error. For the progress display only; it decides nothing.
double steady_state_progress(const SteadyStateAssessment& assessment, const SteadyStateSettings& settings,
                             double strain);

}  // namespace shearstudy
