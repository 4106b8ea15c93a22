// The study session; see session.h.
#include "engine/run/session.h"

#include <algorithm>
#include <cstdio>
#include <span>
#include <utility>

#include <fmt/format.h>
#include <nlohmann/json.hpp>
#include <oneapi/tbb/info.h>

#include "engine/study/study_text.h"

namespace shearstudy {

int simulation_threads(const RunCommandOptions& options) {
  return options.threads > 0 ? options.threads : std::max(1, tbb::info::default_concurrency());
}

std::vector<std::size_t> shard_runs(const std::vector<RunSpec>& runs, StudyShard shard) {
  std::vector<std::size_t> order(runs.size());
  std::vector<double> cost(runs.size());
  for (std::size_t i = 0; i < runs.size(); ++i) {
    order[i] = i;
    cost[i] = estimated_cost(runs[i]);
  }
  std::stable_sort(order.begin(), order.end(), [&](std::size_t a, std::size_t b) { return cost[a] > cost[b]; });
  const auto slices = static_cast<std::size_t>(std::max(shard.count, 1));
  std::vector<double> load(slices, 0.0);
  std::vector<std::size_t> mine;
  for (std::size_t run : order) {
    const auto lightest = static_cast<std::size_t>(std::min_element(load.begin(), load.end()) - load.begin());
    load[lightest] += cost[run];
    if (lightest + 1 == static_cast<std::size_t>(shard.index)) mine.push_back(run);
  }
  std::sort(mine.begin(), mine.end());
  return mine;
}

StudySession::StudySession(const RunCommandOptions& options, std::atomic<bool>& stop)
    : options_(options), stop_(stop) {}

std::optional<int> StudySession::prepare(ProgressMode mode, const std::string& executor) {
  // Until the study is known, notes (an MPI rank signalled while the study is refused) print as they will after.
  progress_.emplace(mode, labels_, study_.runs, 0, 0, &stop_);
  if (const std::optional<int> refused = validate()) return refused;
  try {
    // The lock first (it checks the path as the store does): a second writer is refused before it opens.
    writer_lock_.emplace(options_.db_path);
    store_.emplace(options_.db_path);
    study_id_ =
        store_->register_study(study_.name, study_.spec.dump(), study_.base.dump(), study_.runs, options_.shard);
  } catch (const StoreError& error) {
    fmt::print(stderr, "shearstudy: {}\n", error.what());
    return exit_status::usage;
  } catch (const nlohmann::json::exception& error) {
    // The store checks the JSON it holds before it reads it; one that still cannot be read is refused the same way.
    fmt::print(stderr, "shearstudy: results store '{}' holds JSON that cannot be read ({}): nothing was run\n",
               options_.db_path, error.what());
    return exit_status::usage;
  }
  try {
    schedule(mode, executor);
  } catch (const std::exception& error) {
    fmt::print(stderr, "shearstudy: {}\n", error.what());
    return exit_status::failures;
  }
  return std::nullopt;
}

std::optional<int> StudySession::validate() {
  if (options_.threads < 0) {
    fmt::print(stderr, "shearstudy: --threads must be 0 (every core) or a positive number, got {}\n", options_.threads);
    return exit_status::usage;
  }
  if (const auto& shard = options_.shard; shard && (shard->count < 1 || shard->index < 1 || shard->index > shard->count)) {
    fmt::print(stderr, "shearstudy: --shard: expected I/N with 1 <= I <= N, got {}/{}\n", shard->index, shard->count);
    return exit_status::usage;
  }
  StudyParseResult parsed = load_study_file(options_.study_path);
  if (!parsed.study) {
    print_study_errors(options_.study_path, parsed.errors);
    return exit_status::usage;
  }
  if (parsed.study->runs.size() > kLargeStudyRuns && !options_.yes) {
    fmt::print(stderr, "{}: the study has {} runs, more than {}: check its grids, or pass --yes to run it\n",
               options_.study_path, parsed.study->runs.size(), kLargeStudyRuns);
    return exit_status::usage;
  }
  study_ = std::move(*parsed.study);
  labels_ = run_labels(study_);
  return std::nullopt;
}

void StudySession::schedule(ProgressMode mode, const std::string& executor) {
  const std::int64_t recovered = store_->recover_stale_runs(study_id_);
  std::vector<std::string> specs;
  std::vector<RunSpec> columns;
  for (const RunSpec& run : study_.runs) {
    specs.push_back(run_spec_to_json(run).dump());
    columns.push_back(run);
  }
  const std::vector<ResultsStore::RunRow> rows = store_->sync_runs(study_id_, specs, columns);
  run_ids_.resize(rows.size());
  status_.resize(rows.size());
  // Every run is registered, in study order, so that a shard's run ids are those of one process; only the
  // shard's own are run.
  in_shard_.assign(rows.size(), !options_.shard);
  if (options_.shard)
    for (std::size_t i : shard_runs(study_.runs, *options_.shard)) in_shard_[i] = true;
  const auto shard_size = static_cast<std::size_t>(std::count(in_shard_.begin(), in_shard_.end(), true));
  std::size_t finished_before = 0;
  for (std::size_t i = 0; i < rows.size(); ++i) {
    run_ids_[i] = rows[i].id;
    status_[i] = rows[i].status;
    if (!in_shard_[i]) continue;
    if (rows[i].status == run_status::pending || rows[i].status == run_status::interrupted)
      jobs_.push_back({i, rows[i].status == run_status::interrupted});
    else
      ++finished_before;
  }
  // Most expensive first, so that the longest runs do not start last and stretch the makespan: each executor
  // takes the next job as it frees a thread, which is greedy list scheduling in decreasing cost order, whose
  // makespan is within 4/3 of the best possible.
  std::stable_sort(jobs_.begin(), jobs_.end(), [&](const QueuedRun& a, const QueuedRun& b) {
    return estimated_cost(study_.runs[a.index]) > estimated_cost(study_.runs[b.index]);
  });

  progress_.emplace(mode, labels_, study_.runs, shard_size, finished_before, &stop_);
  if (recovered > 0)
    note(fmt::format("{} run(s) left running by a process that stopped are now interrupted; they continue from "
                     "their last checkpoint",
                     recovered));
  note(fmt::format("{}: {} runs, {} finished before; running {} on {} into {}", study_title(),
                   runs_text(shard_size), finished_before, jobs_.size(), executor, options_.db_path));
  for (const QueuedRun& job : jobs_) progress_->queue(job.index);
}

std::optional<RunJob> StudySession::next_job() {
  if (stop_.load() || !jobs_left()) return std::nullopt;
  const QueuedRun& queued = jobs_[next_++];
  RunJob job{queued.index, run_ids_[queued.index], study_.runs[queued.index], std::nullopt};
  try {
    if (queued.resume)
      if (const std::optional<Checkpoint> checkpoint = store_->load_checkpoint(job.run_id))
        job.checkpoint.emplace(reinterpret_cast<const char*>(checkpoint->state.data()), checkpoint->state.size());
  } catch (const std::exception& error) {
    fail(error);
    return std::nullopt;
  }
  return job;
}

void StudySession::apply(const RunEvent& event, std::optional<int> rank) {
  // Under MPI the lines name the rank that ran the run.
  const std::string on_rank = rank ? fmt::format(" on rank {}", *rank) : std::string();
  const std::string of_rank = rank ? fmt::format(" (rank {})", *rank) : std::string();
  try {
    const std::size_t index = run_index(event);
    const std::int64_t run_id = run_ids_.at(index);
    const std::string& label = labels_.at(index);
    std::visit(Overloaded{
                   [&](const RunStarted& e) {
                     store_->mark_running(run_id);
                     progress_->started(index, e.resumed_at.value_or(0.0));
                     if (rank && e.resumed_at)
                       note(fmt::format("{}: continues from its checkpoint at strain {:.2f}{}", label, *e.resumed_at,
                                        on_rank));
                   },
                   [&](const RunCheckpointed& e) {
                     store_->save_checkpoint(run_id, e.strain, e.steps, std::as_bytes(std::span(e.state)));
                   },
                   [&](const RunNote& e) { note(fmt::format("{}: {}", label, e.text)); },
                   [&](const RunFinished& e) {
                     store_->store_finished_run(e.run);
                     status_[index] = e.run.status;
                     run_seconds_ += e.wall_s;
                     progress_->ended(index, e.run.total_strain, true, true,
                                      fmt::format("{:<13} {}: {}; {:.1f} s{}", e.run.status, label,
                                                  result_text(e.run), e.wall_s, on_rank));
                   },
                   [&](const RunFailed& e) {
                     store_->store_failed_run(run_id, e.reason, e.steps, e.strain);
                     status_[index] = run_status::failed;
                     run_seconds_ += e.wall_s;
                     progress_->ended(index, e.strain, true, true,
                                      fmt::format("{:<13} {}: {}{}", "failed", label, e.reason, of_rank));
                   },
                   [&](const RunInterrupted& e) {
                     store_->mark_interrupted(run_id);
                     status_[index] = run_status::interrupted;
                     run_seconds_ += e.wall_s;
                     // Under MPI without the count, as the MPI driver has always printed it.
                     progress_->ended(index, e.strain, false, !rank,
                                      fmt::format("{:<13} {}: at strain {:.2f}, checkpointed{}", "interrupted", label,
                                                  e.strain, of_rank));
                   },
                   [](const RunNotStarted&) {},
               },
               event);
  } catch (const std::exception& error) {
    fail(error);
  }
}

void StudySession::fail(const std::exception& error) {
  std::lock_guard lock(error_mutex_);
  // Only the first: once the store fails, every later write (runs marked interrupted) fails alike.
  if (store_error_.empty()) {
    store_error_ = error.what();
    note(fmt::format("shearstudy: {}; stopping the study", error.what()));
  }
  stop_.store(true);
}

bool StudySession::failed() const {
  std::lock_guard lock(error_mutex_);
  return !store_error_.empty();
}

int StudySession::summarize(double wall_s, int threads, const std::string& executor, std::string_view resume_how) {
  progress_->stop_display();
  RunTally counts;
  std::size_t shard_size = 0;
  for (std::size_t i = 0; i < status_.size(); ++i)
    if (in_shard_.empty() || in_shard_[i]) {
      counts.add(status_[i]);
      ++shard_size;
    }
  std::string summary = fmt::format("{}: {} runs: {}\n", study_title(), runs_text(shard_size), counts.text());
  if (jobs_.empty() && shard_size == 0) {
    summary += options_.shard ? fmt::format("nothing to run: shard {}/{} is an empty slice (the study has {} runs, "
                                            "fewer than its {} slices)\n",
                                            options_.shard->index, options_.shard->count, study_.runs.size(),
                                            options_.shard->count)
                              : std::string("nothing to run: the study has no runs\n");
  } else if (jobs_.empty()) {
    summary += "nothing to run: every run had finished before\n";
  } else {
    const double efficiency = wall_s > 0 && threads > 0 ? run_seconds_ / (wall_s * threads) : 0.0;
    summary += fmt::format("wall time {} on {}, run time {}, parallel efficiency {:.0f}%\n", duration_text(wall_s),
                           executor, duration_text(run_seconds_), 100 * efficiency);
  }
  // The database this study wrote must still be the file at its path (not deleted or replaced meanwhile).
  const std::string lost = store_ ? store_->lost_file_problem() : std::string();
  if (store_error_.empty()) store_error_ = lost;
  const std::string& db = options_.db_path;
  if (lost.empty())
    summary += fmt::format("results in {}: sqlite3 {} 'select C, kstar, P, P_err from summary'\n", db, shell_word(db));
  if (counts.failed)
    summary += fmt::format("{} run(s) failed: their reasons are in `shearstudy status --db {}`\n", counts.failed,
                           shell_word(db));
  if (options_.shard && lost.empty())
    summary += fmt::format("the other runs of the study are other shards': fold the {} shard databases with "
                           "`shearstudy merge SHARD.sqlite... --into results.sqlite`\n",
                           options_.shard->count);
  // A stop after the last run ended leaves nothing to continue.
  const bool stopped = stop_.load() && counts.interrupted + counts.pending > 0;
  if (stopped && store_error_.empty())
    summary += fmt::format("stopped: {} interrupted and {} pending run(s) continue when the same command runs "
                           "again{}\n",
                           counts.interrupted, counts.pending, resume_how);
  if (!store_error_.empty()) summary += fmt::format("stopped by a results store error: {}\n", store_error_);
  // fputs, not fmt::print, which throws when stdout refuses the write (a closed terminal after SIGHUP): the
  // status below still says how the study ended, and main() reports the failed stream.
  std::fputs(summary.c_str(), stdout);
  std::fflush(stdout);
  if (!store_error_.empty()) return exit_status::failures;
  if (stopped) return exit_status::interrupted;
  return counts.failed ? exit_status::failures : exit_status::ok;
}

std::string StudySession::study_title() const {
  if (!options_.shard) return study_.name;
  return fmt::format("{} shard {}/{}", study_.name, options_.shard->index, options_.shard->count);
}

std::string StudySession::runs_text(std::size_t runs) const {
  if (!options_.shard) return std::to_string(runs);
  return fmt::format("{} of {}", runs, study_.runs.size());
}

void StudySession::close() {
  store_.reset();
  writer_lock_.reset();
}

}  // namespace shearstudy
