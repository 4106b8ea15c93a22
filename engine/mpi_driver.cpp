// The MPI study driver (engine/mpi_driver.h). On every rank the main thread is the only one that calls MPI
// (MPI_THREAD_FUNNELED); beside it a oneTBB flow graph runs the rank's simulations, a function_node with
// concurrency = threads feeding a serial outbox node, as the one-process runner feeds its writer. Rank 0's main
// thread is the coordinator and the writer: it owns the results store, answers each "one thread free" request
// with the most expensive run left, and writes what every rank's outbox sends back. Messages are JSON values
// sent as MessagePack under one tag, so that MPI keeps those between two ranks in order (a run's start, its
// checkpoints, its end), and sent without blocking, so that two ranks never wait on each other's large sends.
#ifdef SHEARSTUDY_WITH_MPI

#include "engine/mpi_driver.h"

#include <fcntl.h>
#include <mpi.h>
#include <signal.h>
#include <sys/file.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <chrono>
#include <climits>
#include <cmath>
#include <condition_variable>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <ctime>
#include <deque>
#include <exception>
#include <list>
#include <mutex>
#include <optional>
#include <span>
#include <stdexcept>
#include <string>
#include <string_view>
#include <thread>
#include <utility>
#include <vector>

#include <fmt/chrono.h>
#include <fmt/format.h>
#include <oneapi/tbb/flow_graph.h>
#include <oneapi/tbb/global_control.h>
#include <oneapi/tbb/info.h>
#include <oneapi/tbb/task_arena.h>

#include "engine/run_simulation.h"
#include "engine/study.h"
#include "engine/study_text.h"
#include "engine/writer_lock.h"
#include "sim/simulation.h"

namespace shearstudy {

namespace {

using Clock = std::chrono::steady_clock;
using json = nlohmann::json;

constexpr int kExitFailures = 1;
constexpr int kExitUsage = 2;
constexpr int kExitInterrupted = 130;

constexpr int kCoordinator = 0;
// One tag for every message: MPI orders messages between two ranks only within a tag.
constexpr int kTag = 1;
// How long a main thread waits for its flow graph's messages before it looks at MPI again: nothing next to a
// run's length, and long enough that polling costs no measurable CPU.
constexpr auto kPollInterval = std::chrono::milliseconds(2);

// The "k" of every message. Rank to rank 0: request (one thread is free: a run, please), stop_request (the rank
// was signalled), started, checkpoint, note, and one end per run (finished, failed, interrupted, not_started),
// then bye (nothing in flight, nothing more to ask). Rank 0 to a rank: job or no_more_work, one per request;
// stop; final (the exit status, after every rank's bye).
namespace kind {
constexpr std::string_view request = "request", stop_request = "stop_request", started = "started",
                           checkpoint = "checkpoint", note = "note", finished = "finished", failed = "failed",
                           interrupted = "interrupted", not_started = "not_started", bye = "bye", job = "job",
                           no_more_work = "no_more_work", stop = "stop", final_status = "final";
}  // namespace kind

bool is_run_end(std::string_view k) {
  return k == kind::finished || k == kind::failed || k == kind::interrupted || k == kind::not_started;
}

double seconds_since(Clock::time_point start) { return std::chrono::duration<double>(Clock::now() - start).count(); }





// ---------------------------------------------------------------------------------------------------------
// Signals, as in one process (study_runner.cpp), plus SIGUSR1: the one signal mpirun forwards without killing
// the ranks a second later. The handler only touches lock-free atomics.

std::atomic<bool> g_stop_requested{false};
std::atomic<int> g_signals_received{0};
static_assert(std::atomic<bool>::is_always_lock_free && std::atomic<int>::is_always_lock_free);

// extern "C" names are global even in an anonymous namespace: this one differs from study_runner.cpp's.
extern "C" void on_mpi_stop_signal(int) {
  if (g_signals_received.fetch_add(1) > 0) _exit(kExitInterrupted);
  g_stop_requested.store(true);
}

class StopSignals {
 public:
  StopSignals() {
    g_stop_requested.store(false);
    g_signals_received.store(0);
    struct sigaction action {};
    action.sa_handler = on_mpi_stop_signal;
    sigemptyset(&action.sa_mask);
    action.sa_flags = SA_RESTART;
    for (std::size_t i = 0; i < kSignals.size(); ++i) sigaction(kSignals[i], &action, &previous_[i]);
    // A file size limit: the write that crosses it fails with EFBIG and the store reports it (as in one process).
    struct sigaction ignore {};
    ignore.sa_handler = SIG_IGN;
    sigemptyset(&ignore.sa_mask);
    sigaction(SIGXFSZ, &ignore, &previous_xfsz_);
  }
  ~StopSignals() {
    for (std::size_t i = 0; i < kSignals.size(); ++i) sigaction(kSignals[i], &previous_[i], nullptr);
    sigaction(SIGXFSZ, &previous_xfsz_, nullptr);
  }
  StopSignals(const StopSignals&) = delete;
  StopSignals& operator=(const StopSignals&) = delete;

 private:
  static constexpr std::array<int, 3> kSignals{SIGINT, SIGTERM, SIGUSR1};
  std::array<struct sigaction, 3> previous_{};
  struct sigaction previous_xfsz_ {};
};

// ---------------------------------------------------------------------------------------------------------
// MPI: nonblocking sends whose buffers live until they complete, and receives of whatever has arrived.

class Transport {
 public:
  Transport() = default;
  Transport(const Transport&) = delete;
  Transport& operator=(const Transport&) = delete;

  void send(int to, const json& message) {
    Outgoing& out = pending_.emplace_back();
    out.bytes = json::to_msgpack(message);
    if (out.bytes.size() > static_cast<std::size_t>(INT_MAX)) {
      pending_.pop_back();
      throw std::length_error(fmt::format("a '{}' message of {} bytes is larger than one MPI message may be",
                                          message.value("k", std::string()), out.bytes.size()));
    }
    MPI_Isend(out.bytes.data(), static_cast<int>(out.bytes.size()), MPI_BYTE, to, kTag, MPI_COMM_WORLD,
              &out.request);
    progress();
  }

  // The next message that has arrived, with its sender; nothing if none has.
  std::optional<std::pair<int, json>> receive() {
    int arrived = 0;
    MPI_Status status;
    MPI_Iprobe(MPI_ANY_SOURCE, kTag, MPI_COMM_WORLD, &arrived, &status);
    if (!arrived) return std::nullopt;
    int count = 0;
    MPI_Get_count(&status, MPI_BYTE, &count);
    std::vector<std::uint8_t> bytes(static_cast<std::size_t>(count));
    // Only this thread receives, so the probed message is the one received.
    MPI_Recv(bytes.data(), count, MPI_BYTE, status.MPI_SOURCE, kTag, MPI_COMM_WORLD, MPI_STATUS_IGNORE);
    return std::make_pair(status.MPI_SOURCE, json::from_msgpack(bytes));
  }

  // Frees the buffers of sends that have completed.
  void progress() {
    for (auto it = pending_.begin(); it != pending_.end();) {
      int done = 0;
      MPI_Test(&it->request, &done, MPI_STATUS_IGNORE);
      it = done ? pending_.erase(it) : std::next(it);
    }
  }

  // Waits for every send: call when the receivers are known to receive them.
  void flush() {
    for (Outgoing& out : pending_) MPI_Wait(&out.request, MPI_STATUS_IGNORE);
    pending_.clear();
  }

 private:
  struct Outgoing {
    std::vector<std::uint8_t> bytes;
    MPI_Request request = MPI_REQUEST_NULL;
  };
  std::list<Outgoing> pending_;  // a list: a buffer must not move while MPI reads it
};

// ---------------------------------------------------------------------------------------------------------
// A rank's flow graph.

struct EngineJob {
  std::size_t index = 0;     // in the study's runs
  std::int64_t run_id = 0;   // in the store
  std::string spec_json;     // run_spec_to_json()
  std::string checkpoint;    // RunCheckpoint::serialize() of an interrupted run; empty to start afresh
};

// A job message (rank 0's next_job()) as the engine takes it.
EngineJob engine_job(const json& message) {
  EngineJob job;
  job.index = message.at("index").get<std::size_t>();
  job.run_id = message.at("run_id").get<std::int64_t>();
  job.spec_json = message.at("spec").get<std::string>();
  if (message.contains("checkpoint")) {
    const json::binary_t& state = message.at("checkpoint").get_binary();
    job.checkpoint.assign(state.begin(), state.end());
  }
  return job;
}

json failed_message(std::size_t index, const std::string& reason, std::int64_t steps, double strain, double wall) {
  return {{"k", kind::failed}, {"index", index}, {"reason", reason}, {"steps", steps}, {"strain", strain},
          {"wall_s", wall}};
}

// The simulations of one rank. Jobs are put in by the main thread, never more than `threads` at once; what the
// runs report collects in the outbox, which the main thread empties with take().
class RankEngine {
 public:
  RankEngine(int threads, std::atomic<bool>& stop)
      : threads_(threads),
        stop_(stop),
        // threads simulations and the outbox, all on TBB workers: the main thread stays outside the arena.
        parallelism_(tbb::global_control::max_allowed_parallelism, static_cast<std::size_t>(threads) + 2),
        arena_(threads + 1, 0) {
    namespace flow = tbb::flow;
    // Built inside the arena, the graph runs its tasks there, whichever thread puts a job in.
    arena_.execute([this] {
      graph_.emplace();
      outbox_.emplace(*graph_, flow::serial, [this](const json& message) {
        {
          std::lock_guard lock(mutex_);
          messages_.push_back(message);
        }
        arrived_.notify_one();
        return flow::continue_msg();
      });
      simulations_.emplace(*graph_, static_cast<std::size_t>(threads_),
                           [this](const EngineJob& job) { return simulate(job); });
      flow::make_edge(*simulations_, *outbox_);
    });
  }
  ~RankEngine() { wait(); }
  RankEngine(const RankEngine&) = delete;
  RankEngine& operator=(const RankEngine&) = delete;

  int threads() const { return threads_; }
  int free_threads() const { return threads_ - in_flight_; }
  bool idle() const { return in_flight_ == 0; }

  void submit(EngineJob job) {
    ++in_flight_;
    simulations_->try_put(std::move(job));
  }

  // Every message the runs have reported, waiting up to `timeout` for the first. A run's messages come in the
  // order it sent them, its end last.
  std::vector<json> take(std::chrono::milliseconds timeout) {
    std::vector<json> out;
    {
      std::unique_lock lock(mutex_);
      arrived_.wait_for(lock, timeout, [this] { return !messages_.empty(); });
      out.assign(std::make_move_iterator(messages_.begin()), std::make_move_iterator(messages_.end()));
      messages_.clear();
    }
    for (const json& message : out)
      if (is_run_end(message.at("k").get<std::string>())) --in_flight_;
    return out;
  }

  void wait() {
    if (graph_) graph_->wait_for_all();
  }

 private:
  // One run, from its job to its end message; never throws. The messages and their texts are those of the
  // one-process runner, so that the store ends up the same.
  json simulate(const EngineJob& job) {
    const std::size_t index = job.index;
    if (stop_.load()) return {{"k", kind::not_started}, {"index", index}};
    const auto start = Clock::now();
    RunControl control;
    control.stop_requested = &stop_;
    json started{{"k", kind::started}, {"index", index}};
    if (!job.checkpoint.empty()) {
      try {
        control.resume_from = open_checkpoint(job.checkpoint, run_spec_from_json(json::parse(job.spec_json)));
        const std::vector<Sample>& samples = control.resume_from->samples;
        started["resumed_at"] = samples.empty() ? 0.0 : samples.back().strain;
      } catch (const std::exception& error) {
        // The run starts again from its packing: slower, and the same results.
        outbox_->try_put(json{{"k", kind::note}, {"index", index},
                              {"text", fmt::format("its checkpoint cannot be read ({}); it starts again",
                                                   error.what())}});
      }
    }
    outbox_->try_put(started);
    try {
      const RunSpec spec = run_spec_from_json(json::parse(job.spec_json));
      // Steps from strain: the kernel's strain is steps * dt * gammadot with gammadot = 1.
      const double dt = SceneConstants::of(spec.scene).contact.dt;
      control.on_checkpoint = [this, index, dt](const RunCheckpoint& checkpoint) {
        const double strain = checkpoint.samples.empty() ? 0.0 : checkpoint.samples.back().strain;
        const std::string state = checkpoint.serialize();
        outbox_->try_put(json{{"k", kind::checkpoint},
                              {"index", index},
                              {"strain", strain},
                              {"steps", std::llround(strain / dt)},
                              {"state", json::binary(json::binary_t::container_type(state.begin(), state.end()))}});
      };
      const RunOutcome outcome = run_simulation(spec, control);
      const double wall = seconds_since(start);
      switch (outcome.end) {
        case RunEnd::converged:
        case RunEnd::max_strain:
          if (const std::optional<FinishedRun> run = finished_run(job.run_id, outcome))
            return {{"k", kind::finished}, {"index", index}, {"run", finished_run_to_wire(*run)}, {"wall_s", wall}};
          return failed_message(index, "internal error: the run ended without an estimate of every quantity",
                                outcome.steps, outcome.strain, wall);
        case RunEnd::interrupted:
          return {{"k", kind::interrupted}, {"index", index}, {"strain", outcome.strain}, {"wall_s", wall}};
        case RunEnd::failed:
          return failed_message(index, outcome.error.empty() ? "failed without a reason" : outcome.error,
                                outcome.steps, outcome.strain, wall);
        case RunEnd::fixed_strain: break;
      }
      return failed_message(index, "internal error: the run stopped at a fixed strain", outcome.steps, outcome.strain,
                            wall);
    } catch (const std::exception& error) {
      return failed_message(index, fmt::format("exception: {}", error.what()), 0, 0.0, seconds_since(start));
    } catch (...) {
      return failed_message(index, "exception of unknown type", 0, 0.0, seconds_since(start));
    }
  }

  const int threads_;
  std::atomic<bool>& stop_;
  int in_flight_ = 0;  // jobs put in whose end has not been taken; main thread only
  std::mutex mutex_;
  std::condition_variable arrived_;
  std::deque<json> messages_;
  tbb::global_control parallelism_;
  tbb::task_arena arena_;
  std::optional<tbb::flow::graph> graph_;
  std::optional<tbb::flow::function_node<json, tbb::flow::continue_msg>> outbox_;
  std::optional<tbb::flow::function_node<EngineJob, json>> simulations_;
};

int threads_of(const RunCommandOptions& options) {
  return options.threads > 0 ? options.threads : std::max(1, tbb::info::default_concurrency());
}

// ---------------------------------------------------------------------------------------------------------
// Ranks other than 0: ask for a run per free thread, run them, send everything back, until told to finish.

int run_worker(const RunCommandOptions& options, std::atomic<bool>& stop, Transport& transport) {
  RankEngine engine(threads_of(options), stop);
  int requests = 0;         // sent and not yet answered
  bool finishing = false;   // told no_more_work or stop: ask for nothing more
  bool stop_reported = false;
  bool bye_sent = false;
  std::optional<int> final_status;
  while (!final_status) {
    if (stop.load() && !stop_reported) {
      transport.send(kCoordinator, {{"k", kind::stop_request}});
      stop_reported = true;
    }
    for (; !finishing && !stop.load() && engine.free_threads() > requests; ++requests)
      transport.send(kCoordinator, {{"k", kind::request}, {"threads", engine.threads()}});
    for (const json& message : engine.take(kPollInterval)) transport.send(kCoordinator, message);
    while (std::optional<std::pair<int, json>> received = transport.receive()) {
      const json& message = received->second;
      const std::string k = message.at("k").get<std::string>();
      if (k == kind::job) {
        --requests;
        engine.submit(engine_job(message));
      } else if (k == kind::no_more_work) {
        --requests;
        finishing = true;
      } else if (k == kind::stop) {
        stop.store(true);
        stop_reported = true;  // rank 0 knows: it asked
        finishing = true;
      } else if (k == kind::final_status) {
        final_status = message.at("status").get<int>();
      }
    }
    transport.progress();
    if (finishing && requests == 0 && engine.idle() && !bye_sent) {
      transport.send(kCoordinator, {{"k", kind::bye}});
      bye_sent = true;
    }
  }
  engine.wait();
  transport.flush();
  return *final_status;
}

// ---------------------------------------------------------------------------------------------------------
// Rank 0.



class Coordinator {
 public:
  Coordinator(const RunCommandOptions& options, std::atomic<bool>& stop, Transport& transport, int world_size)
      : options_(options),
        stop_(stop),
        transport_(transport),
        world_size_(world_size),
        rank_threads_(static_cast<std::size_t>(world_size), 0) {}

  int execute() {
    const std::optional<int> refused = prepare();
    if (!refused) {
      engine_.emplace(threads_of(options_), stop_);
      rank_threads_[kCoordinator] = engine_->threads();
    }
    const auto start = Clock::now();
    serve();
    const double wall = seconds_since(start);
    engine_.reset();
    const int status = refused ? *refused : summarize(wall);
    // Closed before the others hear the status: mpiexec kills what is left of a job once a rank exits non-zero.
    store_.reset();
    writer_lock_.reset();
    for (int rank = 1; rank < world_size_; ++rank) transport_.send(rank, {{"k", kind::final_status}, {"status", status}});
    transport_.flush();
    return status;
  }

 private:
  // What run_study_command does before its flow graph starts. Returns an exit status if the study cannot run;
  // the ranks are then told there is no work.
  std::optional<int> prepare() {
    if (options_.threads < 0) {
      fmt::print(stderr, "shearstudy: --threads must be 0 (every core) or a positive number, got {}\n",
                 options_.threads);
      return kExitUsage;
    }
    StudyParseResult parsed = load_study_file(options_.study_path);
    if (!parsed.study) {
      for (const StudyError& error : parsed.errors)
        fmt::print(stderr, "{}: {}\n", options_.study_path, error.to_string());
      return kExitUsage;
    }
    if (parsed.study->runs.size() > kLargeStudyRuns && !options_.yes) {
      fmt::print(stderr, "{}: the study has {} runs, more than {}: check its grids, or pass --yes to run it\n",
                 options_.study_path, parsed.study->runs.size(), kLargeStudyRuns);
      return kExitUsage;
    }
    study_ = std::move(*parsed.study);
    labels_ = run_labels(study_);
    try {
      store_.emplace(options_.db_path);
      writer_lock_.emplace(options_.db_path);
      study_id_ = store_->register_study(study_.name, study_.spec.dump(), study_.base.dump());
    } catch (const StoreError& error) {
      fmt::print(stderr, "shearstudy: {}\n", error.what());
      return kExitUsage;
    }
    try {
      const std::int64_t recovered = store_->recover_stale_runs(study_id_);
      std::vector<std::string> specs;
      std::vector<RunColumns> columns;
      for (const RunSpec& run : study_.runs) {
        specs.push_back(run_spec_to_json(run).dump());
        columns.push_back(columns_of(run));
      }
      const std::vector<ResultsStore::RunRow> rows = store_->sync_runs(study_id_, specs, columns);
      specs_ = std::move(specs);
      for (std::size_t i = 0; i < rows.size(); ++i) {
        run_ids_.push_back(rows[i].id);
        status_.push_back(rows[i].status);
        if (rows[i].status == run_status::pending || rows[i].status == run_status::interrupted)
          jobs_.push_back({i, rows[i].status == run_status::interrupted});
        else
          ++finished_;
      }
      // Most expensive first, as in one process: every rank asks as it frees a thread, so this is greedy list
      // scheduling in decreasing cost order, whose makespan is within 4/3 of the best possible.
      std::stable_sort(jobs_.begin(), jobs_.end(), [&](const Job& a, const Job& b) {
        return estimated_cost(study_.runs[a.index]) > estimated_cost(study_.runs[b.index]);
      });
      if (recovered > 0)
        note(fmt::format("{} run(s) left running by a process that stopped are now interrupted; they continue from "
                         "their last checkpoint",
                         recovered));
      note(fmt::format("{}: {} runs, {} finished before; running {} on {} MPI ranks into {}", study_.name,
                       study_.runs.size(), finished_, jobs_.size(), world_size_, options_.db_path));
    } catch (const std::exception& error) {
      fmt::print(stderr, "shearstudy: {}\n", error.what());
      return kExitFailures;
    }
    return std::nullopt;
  }

  // Hands out runs and writes what comes back until every rank has said bye and rank 0's own runs have ended.
  void serve() {
    int ranks_left = world_size_ - 1;
    bool stop_sent = false;
    for (;;) {
      if (stop_.load() && !stop_sent) {
        if (store_error_.empty())
          note("stopping: running runs checkpoint and are marked interrupted (a second signal exits at once)");
        for (int rank = 1; rank < world_size_; ++rank) transport_.send(rank, {{"k", kind::stop}});
        stop_sent = true;
      }
      if (engine_) {
        while (!stop_.load() && engine_->free_threads() > 0 && next_ < jobs_.size())
          if (std::optional<json> job = next_job()) engine_->submit(engine_job(*job));
        for (const json& message : engine_->take(kPollInterval)) handle(kCoordinator, message, ranks_left);
      } else {
        std::this_thread::sleep_for(kPollInterval);
      }
      while (std::optional<std::pair<int, json>> received = transport_.receive())
        handle(received->first, received->second, ranks_left);
      transport_.progress();
      if (ranks_left == 0 && (!engine_ || engine_->idle()) && (stop_.load() || next_ >= jobs_.size())) return;
    }
  }

  // The next run as a job message, with its checkpoint if it was interrupted; nothing if the store fails.
  std::optional<json> next_job() {
    const Job& job = jobs_[next_++];
    json message{{"k", kind::job}, {"index", job.index}, {"run_id", run_ids_[job.index]}, {"spec", specs_[job.index]}};
    try {
      if (job.resume)
        if (const std::optional<Checkpoint> checkpoint = store_->load_checkpoint(run_ids_[job.index])) {
          const auto* bytes = reinterpret_cast<const std::uint8_t*>(checkpoint->state.data());
          message["checkpoint"] = json::binary(json::binary_t::container_type(bytes, bytes + checkpoint->state.size()));
        }
    } catch (const std::exception& error) {
      store_failed(error);
      return std::nullopt;
    }
    return message;
  }

  void handle(int rank, const json& message, int& ranks_left) {
    const std::string k = message.at("k").get<std::string>();
    if (k == kind::request) {
      rank_threads_[static_cast<std::size_t>(rank)] = message.at("threads").get<int>();
      std::optional<json> job;
      if (!stop_.load() && next_ < jobs_.size()) job = next_job();
      transport_.send(rank, job ? *job : json{{"k", kind::no_more_work}});
      return;
    }
    if (k == kind::bye) {
      --ranks_left;
      return;
    }
    if (k == kind::stop_request) {
      if (!stop_.load()) note(fmt::format("rank {} was signalled", rank));
      stop_.store(true);
      return;
    }
    const std::size_t index = message.at("index").get<std::size_t>();
    const std::int64_t run_id = run_ids_.at(index);
    const std::string& label = labels_.at(index);
    try {
      if (k == kind::started) {
        store_->mark_running(run_id);
        if (message.contains("resumed_at"))
          note(fmt::format("{}: continues from its checkpoint at strain {:.2f} on rank {}", label,
                           message.at("resumed_at").get<double>(), rank));
      } else if (k == kind::checkpoint) {
        const json::binary_t& state = message.at("state").get_binary();
        store_->save_checkpoint(run_id, message.at("strain").get<double>(), message.at("steps").get<std::int64_t>(),
                                std::as_bytes(std::span(state.data(), state.size())));
      } else if (k == kind::finished) {
        FinishedRun run = finished_run_from_wire(message.at("run"));
        run.run_id = run_id;
        const double wall = message.at("wall_s").get<double>();
        store_->store_finished_run(run);
        status_[index] = run.status;
        run_seconds_ += wall;
        ended(fmt::format("{:<13} {}: {}; {:.1f} s on rank {}", run.status, label, result_text(run), wall, rank));
      } else if (k == kind::failed) {
        const std::string reason = message.at("reason").get<std::string>();
        store_->store_failed_run(run_id, reason, message.at("steps").get<std::int64_t>(),
                                 message.at("strain").get<double>());
        status_[index] = run_status::failed;
        run_seconds_ += message.at("wall_s").get<double>();
        ended(fmt::format("{:<13} {}: {} (rank {})", "failed", label, reason, rank));
      } else if (k == kind::interrupted) {
        store_->mark_interrupted(run_id);
        status_[index] = run_status::interrupted;
        run_seconds_ += message.at("wall_s").get<double>();
        note(fmt::format("{:<13} {}: at strain {:.2f}, checkpointed (rank {})", "interrupted", label,
                         message.at("strain").get<double>(), rank));
      } else if (k == kind::note) {
        note(fmt::format("{}: {}", label, message.at("text").get<std::string>()));
      }
    } catch (const std::exception& error) {
      store_failed(error);
    }
  }

  // A store error stops the study (its results could not be kept) and is reported at the end.
  void store_failed(const std::exception& error) {
    if (store_error_.empty()) store_error_ = error.what();
    stop_.store(true);
    note(fmt::format("shearstudy: {}; stopping the study", error.what()));
  }

  void ended(const std::string& line) { note(fmt::format("[{}/{}] {}", ++finished_, study_.runs.size(), line)); }

  void note(const std::string& line) const {
    if (options_.quiet) return;
    fmt::print(stderr, "{} {}\n", timestamp(), line);
    std::fflush(stderr);
  }

  int summarize(double wall) {
    RunTally counts;
    for (const std::string& status : status_) counts.add(status);
    int threads = 0;
    for (int t : rank_threads_) threads += t;
    std::string summary = fmt::format("{}: {} runs: {}\n", study_.name, study_.runs.size(), counts.text());
    if (jobs_.empty()) {
      summary += "nothing to run: every run had finished before\n";
    } else {
      const double efficiency = wall > 0 && threads > 0 ? run_seconds_ / (wall * threads) : 0.0;
      summary += fmt::format("wall time {} on {} MPI ranks with {} threads in all, run time {}, parallel efficiency "
                             "{:.0f}%\n",
                             duration_text(wall), world_size_, threads, duration_text(run_seconds_), 100 * efficiency);
    }
    return finish_study_summary(std::move(summary), counts, options_.db_path, stop_.load(), store_error_,
                                ", with or without MPI");
  }

  struct Job {
    std::size_t index = 0;
    bool resume = false;  // interrupted: continue from its checkpoint, if it has one
  };

  const RunCommandOptions& options_;
  std::atomic<bool>& stop_;
  Transport& transport_;
  const int world_size_;
  std::vector<int> rank_threads_;  // simulation threads of each rank, as its requests say
  Study study_;
  std::vector<std::string> labels_;
  std::optional<WriterLock> writer_lock_;  // declared before store_: released after the store is closed
  std::optional<ResultsStore> store_;
  std::int64_t study_id_ = 0;
  std::vector<std::string> specs_;  // run_spec_to_json() of each run, as the store keys it
  std::vector<std::int64_t> run_ids_;
  std::vector<std::string> status_;
  std::vector<Job> jobs_;
  std::size_t next_ = 0;      // the next job to hand out
  std::size_t finished_ = 0;  // runs finished before or in this session
  double run_seconds_ = 0;
  std::string store_error_;
  std::optional<RankEngine> engine_;  // rank 0's own simulations; declared last: its runs end before the store
};

// ---------------------------------------------------------------------------------------------------------
// Launch environments.

bool started_by_mpi_launcher() {
  // OpenMPI's mpirun, PMIx launchers (srun --mpi=pmix, prterun), PMI-1/2 launchers (srun --mpi=pmi2, Hydra).
  for (const char* name : {"OMPI_COMM_WORLD_SIZE", "PMIX_RANK", "PMI_RANK", "PMI_SIZE"})
    if (std::getenv(name)) return true;
  return false;
}

// The number of tasks srun started for this job step (1 if srun did not start this process).
long slurm_step_tasks() {
  const char* text = std::getenv("SLURM_STEP_NUM_TASKS");
  return text ? std::max(1L, std::strtol(text, nullptr, 10)) : 1;
}

int refuse_tasks_without_mpi(long tasks) {
  fmt::print(stderr,
             "shearstudy: started by srun as one of {} tasks without an MPI launch environment, so each task would "
             "run the whole study: launch with `srun --mpi=pmix` (see `srun --mpi=list`), or with one task\n",
             tasks);
  return kExitUsage;
}

}  // namespace

// -----------------------------------------------------------------------------------------------------------

json finished_run_to_wire(const FinishedRun& run) {
  json quantities = json::array();
  for (const QuantityResult& q : run.quantities)
    quantities.push_back(json::array({q.mean, q.standard_error, q.n_eff, q.stddev}));
  json samples = json::array();
  for (const Sample& sample : run.samples) {
    json row = json::array({sample.strain});
    for (double value : sample.values) row.push_back(value);
    samples.push_back(std::move(row));
  }
  return {{"run_id", run.run_id},
          {"status", run.status},
          {"steady_state_start_strain", run.steady_state_start_strain},
          {"total_strain", run.total_strain},
          {"steps", run.steps},
          {"particle_count", run.particle_count},
          {"wall_packing_s", run.wall_packing_s},
          {"wall_shearing_s", run.wall_shearing_s},
          {"energy_balance", run.energy_balance},
          {"energy_balance_err", run.energy_balance_err},
          {"quantities", std::move(quantities)},
          {"samples", std::move(samples)}};
}

FinishedRun finished_run_from_wire(const json& wire) {
  FinishedRun run;
  run.run_id = wire.at("run_id").get<std::int64_t>();
  run.status = wire.at("status").get<std::string>();
  run.steady_state_start_strain = wire.at("steady_state_start_strain").get<double>();
  run.total_strain = wire.at("total_strain").get<double>();
  run.steps = wire.at("steps").get<std::int64_t>();
  run.particle_count = wire.at("particle_count").get<std::int64_t>();
  run.wall_packing_s = wire.at("wall_packing_s").get<double>();
  run.wall_shearing_s = wire.at("wall_shearing_s").get<double>();
  run.energy_balance = wire.at("energy_balance").get<double>();
  run.energy_balance_err = wire.at("energy_balance_err").get<double>();
  const json& quantities = wire.at("quantities");
  if (quantities.size() != kQuantityCount)
    throw std::invalid_argument(fmt::format("a finished run with {} quantities, not {}: ranks of different builds?",
                                            quantities.size(), kQuantityCount));
  for (std::size_t q = 0; q < kQuantityCount; ++q) {
    const json& r = quantities.at(q);
    run.quantities[q] = {r.at(0).get<double>(), r.at(1).get<double>(), r.at(2).get<double>(), r.at(3).get<double>()};
  }
  for (const json& row : wire.at("samples")) {
    if (row.size() != kQuantityCount + 1)
      throw std::invalid_argument(fmt::format("a sample of {} values, not {}: ranks of different builds?",
                                              row.size(), kQuantityCount + 1));
    Sample& sample = run.samples.emplace_back();
    sample.strain = row.at(0).get<double>();
    for (std::size_t q = 0; q < kQuantityCount; ++q) sample.values[q] = row.at(q + 1).get<double>();
  }
  return run;
}

int run_study_command_mpi(const RunCommandOptions& options) {
  if (!started_by_mpi_launcher()) {
    if (const long tasks = slurm_step_tasks(); tasks > 1) return refuse_tasks_without_mpi(tasks);
    return run_study_command(options);
  }
  int provided = 0;
  MPI_Init_thread(nullptr, nullptr, MPI_THREAD_FUNNELED, &provided);
  int world_size = 1, rank = 0;
  MPI_Comm_size(MPI_COMM_WORLD, &world_size);
  MPI_Comm_rank(MPI_COMM_WORLD, &rank);
  if (world_size == 1) {
    MPI_Finalize();
    if (const long tasks = slurm_step_tasks(); tasks > 1) return refuse_tasks_without_mpi(tasks);
    return run_study_command(options);
  }
  if (provided < MPI_THREAD_FUNNELED) {
    if (rank == kCoordinator)
      fmt::print(stderr, "shearstudy: this MPI library does not support threads (MPI_THREAD_FUNNELED)\n");
    MPI_Finalize();
    return kExitUsage;
  }
  int status = kExitFailures;
  {
    StopSignals signals;
    try {
      Transport transport;
      status = rank == kCoordinator ? Coordinator(options, g_stop_requested, transport, world_size).execute()
                                    : run_worker(options, g_stop_requested, transport);
    } catch (const std::exception& error) {
      // Nothing sensible is left to do on this rank; the others cannot finish without it. What finished is in
      // the store, and a rerun continues from the last checkpoints.
      fmt::print(stderr, "shearstudy: rank {}: {}\n", rank, error.what());
      std::fflush(stderr);
      MPI_Abort(MPI_COMM_WORLD, kExitFailures);
    }
  }
  MPI_Finalize();
  return status;
}

}  // namespace shearstudy

#endif  // SHEARSTUDY_WITH_MPI
