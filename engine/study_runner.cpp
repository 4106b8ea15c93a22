// The study commands behind `shearstudy run`, `validate` and `status`. A run is one oneTBB flow graph, as in
// oneTBB's fgbzip2 example: an input_node hands out the runs still to do, most expensive first; a function_node
// with concurrency = threads runs each simulation serially on one thread; one serial function_node, the writer,
// makes every write to the results store (runs started, checkpoints, finished and failed runs) in arrival order.
#include "engine/study_runner.h"

#include <fcntl.h>
#include <signal.h>
#include <sys/file.h>
#include <sys/ioctl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <ctime>
#include <exception>
#include <filesystem>
#include <mutex>
#include <optional>
#include <span>
#include <stdexcept>
#include <string>
#include <string_view>
#include <thread>
#include <utility>
#include <variant>
#include <vector>

#include <fmt/chrono.h>
#include <fmt/format.h>
#include <nlohmann/json.hpp>
#include <oneapi/tbb/flow_graph.h>
#include <oneapi/tbb/global_control.h>
#include <oneapi/tbb/info.h>
#include <oneapi/tbb/task_arena.h>

#include "engine/store.h"
#include "engine/writer_lock.h"
#include "engine/study.h"
#include "engine/study_text.h"
#include "sim/simulation.h"

namespace shearstudy {

namespace {

using Clock = std::chrono::steady_clock;
using json = nlohmann::json;

constexpr int kExitOk = 0;
constexpr int kExitFailures = 1;
constexpr int kExitUsage = 2;
constexpr int kExitInterrupted = 130;

double seconds_since(Clock::time_point start) { return std::chrono::duration<double>(Clock::now() - start).count(); }

// ---------------------------------------------------------------------------------------------------------
// Formatting (the rest is shared with the MPI driver: study_text.h)

// A cost in particle-steps as time on one core at the reference speed, rounded as the estimate deserves.
std::string single_core_time_text(double particle_steps) {
  const double minutes = particle_steps / kReferenceParticleStepsPerSecond / 60.0;
  if (minutes < 1) return "under a minute";
  if (minutes < 120) return fmt::format("{:.0f} min", minutes);
  if (minutes < 48 * 60) return fmt::format("{:.1f} h", minutes / 60);
  return fmt::format("{:.1f} days", minutes / (24 * 60));
}




void print_study_errors(const std::string& path, const std::vector<StudyError>& errors) {
  for (const StudyError& error : errors) fmt::print(stderr, "{}: {}\n", path, error.to_string());
}

// ---------------------------------------------------------------------------------------------------------
// Signals. The handler only touches lock-free atomics and write(2), which are async-signal-safe.

std::atomic<bool> g_stop_requested{false};
std::atomic<int> g_signals_received{0};
static_assert(std::atomic<bool>::is_always_lock_free && std::atomic<int>::is_always_lock_free);

extern "C" void on_stop_signal(int) {
  if (g_signals_received.fetch_add(1) > 0) _exit(kExitInterrupted);
  g_stop_requested.store(true);
  constexpr char message[] =
      "\nshearstudy: stopping: running runs checkpoint and are marked interrupted (again to exit at once)\n";
  [[maybe_unused]] const ssize_t written = ::write(STDERR_FILENO, message, sizeof message - 1);
}

// Installs the handler for SIGINT and SIGTERM for its lifetime and restores the previous ones after.
class StopSignals {
 public:
  StopSignals() {
    g_stop_requested.store(false);
    g_signals_received.store(0);
    struct sigaction action {};
    action.sa_handler = on_stop_signal;
    sigemptyset(&action.sa_mask);
    action.sa_flags = SA_RESTART;  // SQLite's and the display's system calls carry on after the handler
    sigaction(SIGINT, &action, &previous_int_);
    sigaction(SIGTERM, &action, &previous_term_);
    // A file size limit (ulimit -f) would kill the process at the write that crosses it; ignored, the write
    // fails with EFBIG instead, and the store reports it and stops the study like any other store error.
    struct sigaction ignore {};
    ignore.sa_handler = SIG_IGN;
    sigemptyset(&ignore.sa_mask);
    sigaction(SIGXFSZ, &ignore, &previous_xfsz_);
  }
  ~StopSignals() {
    sigaction(SIGINT, &previous_int_, nullptr);
    sigaction(SIGTERM, &previous_term_, nullptr);
    sigaction(SIGXFSZ, &previous_xfsz_, nullptr);
  }
  StopSignals(const StopSignals&) = delete;
  StopSignals& operator=(const StopSignals&) = delete;

 private:
  struct sigaction previous_int_ {};
  struct sigaction previous_term_ {};
  struct sigaction previous_xfsz_ {};
};

// ---------------------------------------------------------------------------------------------------------
// Progress: what the workers report, shown as a live line on a terminal or as timestamped lines otherwise.

enum class ProgressMode { live, lines, quiet };

class Progress {
 public:
  Progress(ProgressMode mode, const std::vector<std::string>& labels, const std::vector<RunSpec>& runs,
           std::size_t total, std::size_t finished)
      : mode_(mode), labels_(labels), runs_(runs), total_(total), finished_(finished), state_(runs.size()) {
    for (std::size_t i = 0; i < runs.size(); ++i) state_[i].cost = estimated_cost(runs[i]);
  }
  ~Progress() { stop_display(); }

  void queue(std::size_t index) { state_[index].queued = true; }

  void start_display() {
    if (mode_ != ProgressMode::live) return;
    start_ = Clock::now();
    display_ = std::jthread([this](std::stop_token stop) {
      std::unique_lock lock(mutex_);
      while (!stop.stop_requested()) {
        draw_live_line();
        wake_.wait_for(lock, std::chrono::milliseconds(500), [&] { return stop.stop_requested(); });
      }
    });
  }
  void stop_display() {
    if (!display_.joinable()) return;
    display_.request_stop();
    wake_.notify_all();
    display_.join();
    std::lock_guard lock(mutex_);
    clear_live_line();
  }

  void started(std::size_t index, double strain) {
    std::lock_guard lock(mutex_);
    RunState& s = state_[index];
    s.running = true;
    s.start_strain = s.strain = strain;
  }
  void update(std::size_t index, double strain, double steady) {
    std::lock_guard lock(mutex_);
    state_[index].strain = strain;
    state_[index].steady = steady;
  }
  // A run that will not be worked on again in this session; `line` says how it ended.
  void ended(std::size_t index, double strain, bool finished, const std::string& line) {
    std::lock_guard lock(mutex_);
    RunState& s = state_[index];
    s.running = false;
    s.queued = false;
    s.strain = strain;
    s.ended = true;
    if (finished) ++finished_;
    print_line(fmt::format("[{}/{}] {}", finished_, total_, line));
  }
  void note(const std::string& line) {
    std::lock_guard lock(mutex_);
    print_line(line);
  }

 private:
  struct RunState {
    double cost = 0;  // estimated particle-steps to max_strain
    double start_strain = 0, strain = 0, steady = 0;
    bool queued = false, running = false, ended = false;
  };

  void print_line(const std::string& line) {
    if (mode_ == ProgressMode::quiet) return;
    clear_live_line();
    fmt::print(stderr, "{} {}\n", timestamp(), line);
    if (mode_ == ProgressMode::live) draw_live_line();
    std::fflush(stderr);
  }

  void clear_live_line() {
    if (mode_ != ProgressMode::live || !drawn_) return;
    fmt::print(stderr, "\r\033[K");
    drawn_ = false;
  }

  // The ETA divides the estimated work left by the rate of work done in this session. Work is counted in
  // particle-steps to max_strain, so the ETA is an upper bound as long as the rate holds: runs that reach steady
  // state stop sooner.
  std::string eta() const {
    double done = 0, left = 0;
    for (std::size_t i = 0; i < state_.size(); ++i) {
      const RunState& s = state_[i];
      const double max_strain = runs_[i].steady.max_strain;
      if (s.running || s.ended) done += s.cost * std::max(0.0, s.strain - s.start_strain) / max_strain;
      if (s.running || (s.queued && !s.ended)) left += s.cost * std::max(0.0, 1.0 - s.strain / max_strain);
    }
    const double elapsed = seconds_since(start_);
    if (done <= 0 || elapsed <= 0) return "ETA ?";
    return "ETA <" + duration_text(std::ceil(left / (done / elapsed)));
  }

  void draw_live_line() {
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
    fmt::print(stderr, "\r\033[K{}", line);
    std::fflush(stderr);
    drawn_ = true;
  }

  const ProgressMode mode_;
  const std::vector<std::string>& labels_;
  const std::vector<RunSpec>& runs_;
  const std::size_t total_;
  std::size_t finished_;
  std::vector<RunState> state_;
  Clock::time_point start_ = Clock::now();
  bool drawn_ = false;
  std::mutex mutex_;
  std::condition_variable_any wake_;
  std::jthread display_;
};

// ---------------------------------------------------------------------------------------------------------
// The flow graph's messages.

// A run to do: its index in the study and its row in the store.
struct Job {
  std::size_t index = 0;
  std::int64_t run_id = 0;
  bool resume = false;  // interrupted: continue from its checkpoint, if it has one
};

// Messages to the writer, in the order a run sends them: Started, Checkpoint..., then one of the ends.
struct StartedMessage {
  std::size_t index = 0;
};
struct CheckpointMessage {
  std::size_t index = 0;
  double strain = 0;
  std::int64_t steps = 0;
  std::string state;  // RunCheckpoint::serialize()
};
struct FinishedMessage {
  std::size_t index = 0;
  FinishedRun run;
  double wall_s = 0;  // this session's
};
struct FailedMessage {
  std::size_t index = 0;
  std::string reason;
  std::int64_t steps = 0;
  double strain = 0;
  double wall_s = 0;
};
struct InterruptedMessage {
  std::size_t index = 0;
  double strain = 0;
  double wall_s = 0;
};
// A job handed out just before a stop was requested, and not started: its row stays as it was.
struct NotStartedMessage {};

using Message = std::variant<NotStartedMessage, StartedMessage, CheckpointMessage, FinishedMessage, FailedMessage,
                             InterruptedMessage>;

template <class... F>
struct Overloaded : F... {
  using F::operator()...;
};

}  // namespace

// Shared with engine/mpi_driver.cpp: the MPI ranks store outcomes as one process does.
std::optional<FinishedRun> finished_run(std::int64_t run_id, const RunOutcome& outcome) {
  if (outcome.assessment.estimates.size() != kQuantityCount) return std::nullopt;
  FinishedRun run;
  run.run_id = run_id;
  run.status = std::string(outcome.end == RunEnd::converged ? run_status::done : run_status::not_converged);
  run.steady_state_start_strain = outcome.assessment.cut_strain;
  run.total_strain = outcome.strain;
  run.steps = outcome.steps;
  run.particle_count = static_cast<std::int64_t>(outcome.particles);
  run.wall_packing_s = outcome.packing_seconds;
  run.wall_shearing_s = outcome.shearing_seconds;
  run.energy_balance = outcome.energy_balance.mean;
  run.energy_balance_err = outcome.energy_balance.standard_error;
  for (std::size_t q = 0; q < kQuantityCount; ++q) {
    const Estimate& e = outcome.assessment.estimates[q];
    run.quantities[q] = {e.mean, e.standard_error, e.n_eff, e.stddev};
  }
  run.samples = downsample(outcome.samples, kMaxSamplesPerRun);
  return run;
}

namespace {


// ---------------------------------------------------------------------------------------------------------
// One `run` command.


class StudyRun {
 public:
  StudyRun(const RunCommandOptions& options, const StudyRunHooks& hooks, std::atomic<bool>& stop, Study study,
           int threads)
      : options_(options),
        simulate_(hooks.simulate ? hooks.simulate
                                 : [](const RunSpec& s, const RunControl& c) { return run_simulation(s, c); }),
        stop_(stop),
        study_(std::move(study)),
        threads_(threads),
        labels_(run_labels(study_)) {}

  int execute() {
    try {
      // The store first: it says best what is wrong with an unusable path, and opening writes nothing.
      store_.emplace(options_.db_path);
      writer_lock_.emplace(options_.db_path);
      study_id_ = store_->register_study(study_.name, study_.spec.dump(), study_.base.dump());
    } catch (const StoreError& error) {
      fmt::print(stderr, "shearstudy: {}\n", error.what());
      return kExitUsage;
    }
    try {
      return schedule();
    } catch (const std::exception& error) {
      fmt::print(stderr, "shearstudy: {}\n", error.what());
      return kExitFailures;
    }
  }

 private:
  int schedule() {
    const std::int64_t recovered = store_->recover_stale_runs(study_id_);
    std::vector<std::string> specs;
    std::vector<RunColumns> columns;
    for (const RunSpec& run : study_.runs) {
      specs.push_back(run_spec_to_json(run).dump());
      columns.push_back(columns_of(run));
    }
    const std::vector<ResultsStore::RunRow> rows = store_->sync_runs(study_id_, specs, columns);
    run_ids_.resize(rows.size());
    status_.resize(rows.size());
    std::vector<Job> jobs;
    std::size_t finished_before = 0;
    for (std::size_t i = 0; i < rows.size(); ++i) {
      run_ids_[i] = rows[i].id;
      status_[i] = rows[i].status;
      if (rows[i].status == run_status::pending || rows[i].status == run_status::interrupted)
        jobs.push_back({i, rows[i].id, rows[i].status == run_status::interrupted});
      else
        ++finished_before;
    }
    // Most expensive first, so that the longest runs do not start last and stretch the makespan.
    std::stable_sort(jobs.begin(), jobs.end(), [&](const Job& a, const Job& b) {
      return estimated_cost(study_.runs[a.index]) > estimated_cost(study_.runs[b.index]);
    });

    const ProgressMode mode = options_.quiet              ? ProgressMode::quiet
                              : ::isatty(STDERR_FILENO) ? ProgressMode::live
                                                        : ProgressMode::lines;
    progress_.emplace(mode, labels_, study_.runs, study_.runs.size(), finished_before);
    if (recovered > 0)
      progress_->note(fmt::format("{} run(s) left running by a process that stopped are now interrupted; they "
                                  "continue from their last checkpoint",
                                  recovered));
    progress_->note(fmt::format("{}: {} runs, {} finished before; running {} on {} thread{} into {}", study_.name,
                                study_.runs.size(), finished_before, jobs.size(), threads_, threads_ == 1 ? "" : "s",
                                options_.db_path));
    for (const Job& job : jobs) progress_->queue(job.index);

    const auto start = Clock::now();
    if (!jobs.empty()) run_graph(jobs);
    const double wall = seconds_since(start);
    progress_->stop_display();
    return summarize(jobs.size(), wall);
  }

  void run_graph(const std::vector<Job>& jobs) {
    // One thread more than simulations, in an arena of that size (the default arena has one slot per core, and
    // global_control alone would not enlarge it): the writer's short tasks then always find a free thread, so
    // a run's start and its checkpoints are written when they happen rather than when some simulation ends.
    // That thread sleeps between writes, so the simulations still use `threads` cores.
    const int arena_threads = threads_ + 1;
    tbb::global_control parallelism(tbb::global_control::max_allowed_parallelism,
                                    static_cast<std::size_t>(arena_threads));
    tbb::task_arena arena(arena_threads);
    arena.execute([&] { run_graph_in_arena(jobs); });
  }

  void run_graph_in_arena(const std::vector<Job>& jobs) {
    namespace flow = tbb::flow;
    flow::graph graph;
    std::size_t next = 0;
    flow::input_node<Job> source(graph, [&](tbb::flow_control& control) -> Job {
      if (next == jobs.size() || stop_.load()) {
        control.stop();
        return {};
      }
      return jobs[next++];
    });
    flow::function_node<Message, flow::continue_msg> writer(graph, flow::serial, [this](const Message& message) {
      write(message);
      return flow::continue_msg();
    });
    // Rejecting: the source hands out a job only when a simulation slot is free, so that the order holds and
    // a stop leaves the rest of the jobs untouched.
    flow::function_node<Job, Message, flow::rejecting> simulations(
        graph, static_cast<std::size_t>(threads_), [this, &writer](const Job& job) { return simulate(job, writer); });
    flow::make_edge(source, simulations);
    flow::make_edge(simulations, writer);
    progress_->start_display();
    source.activate();
    graph.wait_for_all();
  }

  // A worker: runs one job and returns how it ended. Never throws: a throwing simulation is a failed run.
  Message simulate(const Job& job, tbb::flow::function_node<Message, tbb::flow::continue_msg>& writer) {
    if (stop_.load()) return NotStartedMessage{};
    const RunSpec& spec = study_.runs[job.index];
    const std::size_t index = job.index;
    writer.try_put(StartedMessage{index});
    const auto start = Clock::now();
    try {
      RunControl control;
      control.stop_requested = &stop_;
      double start_strain = 0;
      if (job.resume) {
        if (const std::optional<Checkpoint> checkpoint = store_->load_checkpoint(job.run_id)) {
          try {
            control.resume_from = open_checkpoint(
                std::string(reinterpret_cast<const char*>(checkpoint->state.data()), checkpoint->state.size()), spec);
            start_strain = checkpoint->strain;
          } catch (const std::exception& error) {
            // The run starts again from its packing: slower, and the same results.
            progress_->note(fmt::format("{}: its checkpoint cannot be read ({}); it starts again", labels_[index],
                                        error.what()));
          }
        }
      }
      // Steps from strain: the kernel's strain is steps * dt * gammadot with gammadot = 1.
      const double dt = SceneConstants::of(spec.scene).contact.dt;
      control.on_checkpoint = [&writer, index, dt](const RunCheckpoint& checkpoint) {
        const double strain = checkpoint.samples.empty() ? 0.0 : checkpoint.samples.back().strain;
        writer.try_put(CheckpointMessage{index, strain, std::llround(strain / dt), checkpoint.serialize()});
      };
      control.on_progress = [this, index, &spec](double strain, const SteadyStateAssessment& assessment) {
        progress_->update(index, strain, steady_state_progress(assessment, spec.steady, strain));
      };
      progress_->started(index, start_strain);
      const RunOutcome outcome = simulate_(spec, control);
      const double wall = seconds_since(start);
      switch (outcome.end) {
        case RunEnd::converged:
        case RunEnd::max_strain:
          if (auto run = finished_run(job.run_id, outcome)) return FinishedMessage{index, std::move(*run), wall};
          return FailedMessage{index, "internal error: the run ended without an estimate of every quantity",
                               outcome.steps, outcome.strain, wall};
        case RunEnd::interrupted: return InterruptedMessage{index, outcome.strain, wall};
        case RunEnd::failed:
          return FailedMessage{index, outcome.error.empty() ? "failed without a reason" : outcome.error, outcome.steps,
                               outcome.strain, wall};
        case RunEnd::fixed_strain: break;
      }
      return FailedMessage{index, "internal error: the run stopped at a fixed strain", outcome.steps, outcome.strain,
                           wall};
    } catch (const std::exception& error) {
      return FailedMessage{index, fmt::format("exception: {}", error.what()), 0, 0.0, seconds_since(start)};
    } catch (...) {
      return FailedMessage{index, "exception of unknown type", 0, 0.0, seconds_since(start)};
    }
  }

  // The writer: the only place the flow graph writes to the store. A store error stops the study (its results
  // could not be kept) and is reported at the end.
  void write(const Message& message) {
    try {
      std::visit(Overloaded{
                     [](const NotStartedMessage&) {},
                     [&](const StartedMessage& m) { store_->mark_running(run_ids_[m.index]); },
                     [&](const CheckpointMessage& m) {
                       store_->save_checkpoint(run_ids_[m.index], m.strain, m.steps, std::as_bytes(std::span(m.state)));
                     },
                     [&](const FinishedMessage& m) {
                       store_->store_finished_run(m.run);
                       status_[m.index] = m.run.status;
                       run_seconds_ += m.wall_s;
                       progress_->ended(m.index, m.run.total_strain, true,
                                        fmt::format("{:<13} {}: {}; {:.1f} s", m.run.status, labels_[m.index],
                                                    result_text(m.run), m.wall_s));
                     },
                     [&](const FailedMessage& m) {
                       store_->store_failed_run(run_ids_[m.index], m.reason, m.steps, m.strain);
                       status_[m.index] = run_status::failed;
                       run_seconds_ += m.wall_s;
                       progress_->ended(m.index, m.strain, true,
                                        fmt::format("{:<13} {}: {}", "failed", labels_[m.index], m.reason));
                     },
                     [&](const InterruptedMessage& m) {
                       store_->mark_interrupted(run_ids_[m.index]);
                       status_[m.index] = run_status::interrupted;
                       run_seconds_ += m.wall_s;
                       progress_->ended(m.index, m.strain, false,
                                        fmt::format("{:<13} {}: at strain {:.2f}, checkpointed", "interrupted",
                                                    labels_[m.index], m.strain));
                     },
                 },
                 message);
    } catch (const std::exception& error) {
      // Only the first: once the store fails, every later write (runs marked interrupted) fails alike.
      if (store_error_.empty()) {
        store_error_ = error.what();
        progress_->note(fmt::format("shearstudy: {}; stopping the study", error.what()));
      }
      stop_.store(true);
    }
  }

  int summarize(std::size_t jobs, double wall) {
    RunTally counts;
    for (const std::string& status : status_) counts.add(status);
    std::string summary = fmt::format("{}: {} runs: {}\n", study_.name, study_.runs.size(), counts.text());
    if (jobs == 0) {
      summary += "nothing to run: every run had finished before\n";
    } else {
      const double efficiency = wall > 0 ? run_seconds_ / (wall * threads_) : 0.0;
      summary += fmt::format("wall time {} on {} thread{}, run time {}, parallel efficiency {:.0f}%\n",
                             duration_text(wall), threads_, threads_ == 1 ? "" : "s", duration_text(run_seconds_),
                             100 * efficiency);
    }
    return finish_study_summary(std::move(summary), counts, options_.db_path, stop_.load(), store_error_,
                                "");
  }

  const RunCommandOptions& options_;
  const std::function<RunOutcome(const RunSpec&, const RunControl&)> simulate_;
  std::atomic<bool>& stop_;
  const Study study_;
  const int threads_;
  const std::vector<std::string> labels_;
  std::optional<WriterLock> writer_lock_;  // declared before store_: released after the store is closed
  std::optional<ResultsStore> store_;
  std::int64_t study_id_ = 0;
  std::vector<std::int64_t> run_ids_;
  std::optional<Progress> progress_;
  // Written by the writer only (serial), read after the graph has finished.
  std::vector<std::string> status_;
  double run_seconds_ = 0;
  std::string store_error_;
};

}  // namespace

// -----------------------------------------------------------------------------------------------------------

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

int run_study_command(const RunCommandOptions& options) {
  StopSignals signals;
  StudyRunHooks hooks;
  hooks.stop_flag = &g_stop_requested;
  return run_study_command(options, hooks);
}

int run_study_command(const RunCommandOptions& options, const StudyRunHooks& hooks) {
  if (options.threads < 0) {
    fmt::print(stderr, "shearstudy: --threads must be 0 (every core) or a positive number, got {}\n", options.threads);
    return kExitUsage;
  }
  StudyParseResult parsed = load_study_file(options.study_path);
  if (!parsed.study) {
    print_study_errors(options.study_path, parsed.errors);
    return kExitUsage;
  }
  if (parsed.study->runs.size() > kLargeStudyRuns && !options.yes) {
    fmt::print(stderr, "{}: the study has {} runs, more than {}: check its grids, or pass --yes to run it\n",
               options.study_path, parsed.study->runs.size(), kLargeStudyRuns);
    return kExitUsage;
  }
  const int threads = options.threads > 0 ? options.threads : std::max(1, tbb::info::default_concurrency());
  std::atomic<bool> own_stop{false};
  std::atomic<bool>& stop = hooks.stop_flag ? *hooks.stop_flag : own_stop;
  StudyRun run(options, hooks, stop, std::move(*parsed.study), threads);
  return run.execute();
}

int validate_study_command(const std::string& path) {
  const StudyParseResult parsed = load_study_file(path);
  if (!parsed.study) {
    print_study_errors(path, parsed.errors);
    return kExitUsage;
  }
  const Study& study = *parsed.study;
  double cost = 0;
  for (const RunSpec& run : study.runs) cost += estimated_cost(run);
  fmt::print("{}: {} runs ({} points x {} replica{}), estimated cost {} particle-steps (at most {} on one core at {} "
             "particle-steps/s; runs that reach steady state stop sooner)\n",
             study.name, study.runs.size(), study.point_count, study.replicas, study.replicas == 1 ? "" : "s",
             short_number(cost), single_core_time_text(cost), short_number(kReferenceParticleStepsPerSecond));
  if (study.runs.size() > kLargeStudyRuns)
    fmt::print("note: more than {} runs; `shearstudy run` asks for --yes\n", kLargeStudyRuns);
  return kExitOk;
}

int status_command(const std::string& db_path) {
  std::error_code error;
  if (!std::filesystem::is_regular_file(db_path, error)) {
    fmt::print(stderr, "shearstudy: no results store at '{}'\n", db_path);
    return kExitUsage;
  }
  try {
    ResultsStore store(db_path);
    const std::vector<StudyStatus> studies = store.study_status();
    if (studies.empty()) fmt::print("{}: no studies\n", db_path);
    for (const StudyStatus& study : studies) {
      const StatusCounts& c = study.counts;
      fmt::print("{}: {} runs: {} done, {} not_converged, {} failed, {} running, {} interrupted, {} pending\n",
                 study.name, c.total(), c.done, c.not_converged, c.failed, c.running, c.interrupted, c.pending);
      double cost_left = 0;
      std::size_t unreadable = 0;
      for (const ResultsStore::RunRow& row : store.runs_of_study(study.id)) {
        // Running runs too: work that is in progress is not done (and a killed process leaves them so).
        if (row.status != run_status::pending && row.status != run_status::interrupted &&
            row.status != run_status::running)
          continue;
        try {
          cost_left += estimated_cost(run_spec_from_json(json::parse(row.spec_json)));
        } catch (const std::exception&) {
          ++unreadable;  // a run spec from another version of shearstudy
        }
      }
      const std::string left =
          cost_left > 0 ? fmt::format("{} particle-steps (at most {} on one core)", short_number(cost_left),
                                      single_core_time_text(cost_left))
                        : std::string("none");
      fmt::print("  created {} by shearstudy {}; estimated cost left: {}{}\n", study.created, study.code_version, left,
                 unreadable ? fmt::format(", {} run(s) not counted", unreadable) : std::string());
      for (const RunFailure& failure : study.failures) {
        std::string run = failure.spec_json;
        try {
          run = describe_run(run_spec_from_json(json::parse(failure.spec_json)));
        } catch (const std::exception&) {
        }
        fmt::print("  failed: run {} ({}): {}\n", failure.run_id, run, failure.error);
      }
    }
  } catch (const StoreError& e) {
    fmt::print(stderr, "shearstudy: {}\n", e.what());
    return kExitUsage;
  }
  return kExitOk;
}

}  // namespace shearstudy
