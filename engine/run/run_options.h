// What a study run is given: the options of `shearstudy run` and the hooks tests replace, with the exit statuses
// every command returns (exit_status.h). The session (session.h), both transports and the CLI share them.
#pragma once

#include <atomic>
#include <functional>
#include <optional>
#include <string>

#include "engine/run/exit_status.h"
#include "engine/run/run_simulation.h"
#include "engine/store/rows.h"
#include "engine/study/run_spec.h"

namespace shearstudy {

struct RunCommandOptions {
  std::string study_path;
  std::string db_path = "results.sqlite";
  int threads = 0;     // simulations at once, each serial on one thread; 0: every core (tbb::info)
  bool yes = false;    // run studies of more than kLargeStudyRuns runs
  bool quiet = false;  // print only the final summary
  // --shard I/N: run only slice I (1-based) of the N slices of the study (shard_runs in session.h), into a
  // database of its own that records the slice; `shearstudy merge` folds the shards.
  std::optional<StudyShard> shard;
  // --serve [PORT]: the web status page (engine/web/server.h) on serve_bind:PORT while the study runs.
  std::optional<int> serve_port;
  std::string serve_bind = "127.0.0.1";
};

// What the tests replace. With a stop flag given, no signal handlers are installed: setting the flag has the
// effect of the first SIGINT. `simulate` stands in for run_simulation (it may wrap it, or throw).
struct StudyRunHooks {
  std::atomic<bool>* stop_flag = nullptr;
  std::function<RunOutcome(const RunSpec&, const RunControl&)> simulate;
};

}  // namespace shearstudy
