// The study commands: `run` (a study file into the results store, resumable), `validate` (a study file's size
// and cost) and `status` (what a results store holds). engine/cli/main.cpp parses the command line and calls these;
// each returns the process exit status. A `run` is one study session (session.h) carried out by the oneTBB flow
// graph (flow_graph.h) or, under an MPI launcher, across MPI ranks (mpi_transport.h).
#pragma once

#include <atomic>
#include <functional>
#include <optional>
#include <string>

#include "engine/run/run_simulation.h"
#include "engine/study/run_spec.h"

namespace shearstudy {

// The exit statuses of the study commands.
namespace exit_status {
inline constexpr int ok = 0;            // every run finished (done or not_converged)
inline constexpr int failures = 1;      // some run failed, or the store failed mid-study
inline constexpr int usage = 2;         // nothing was run: invalid study, too large without --yes, changed base,
                                        // unusable store
inline constexpr int interrupted = 130; // stopped by a signal; the same command continues the study
}  // namespace exit_status

struct RunCommandOptions {
  std::string study_path;
  std::string db_path = "results.sqlite";
  int threads = 0;     // simulations at once, each serial on one thread; 0: every core (tbb::info)
  bool yes = false;    // run studies of more than kLargeStudyRuns runs
  bool quiet = false;  // print only the final summary
  // --serve [PORT]: the web status page (engine/web/server.h) on serve_bind:PORT while the study runs.
  std::optional<int> serve_port;
  std::string serve_bind = "127.0.0.1";
};

// Runs a study: validates it (nothing is written when it is invalid), registers it and its runs in the store,
// marks runs a killed process left `running` as interrupted, and runs every pending and interrupted run
// (interrupted ones from their checkpoint), most expensive first, `threads` at once. Finished, not-converged and
// failed runs are skipped. SIGINT or SIGTERM: running runs checkpoint and are marked interrupted, no new run
// starts, and the command returns 130; a second signal exits the process at once with _exit(130).
int run_study_command(const RunCommandOptions& options);

// What the tests replace. With a stop flag given, no signal handlers are installed: setting the flag has the
// effect of the first SIGINT. `simulate` stands in for run_simulation (it may wrap it, or throw).
struct StudyRunHooks {
  std::atomic<bool>* stop_flag = nullptr;
  std::function<RunOutcome(const RunSpec&, const RunControl&)> simulate;
};
int run_study_command(const RunCommandOptions& options, const StudyRunHooks& hooks);

// Prints "NAME: R runs (P points x K replicas), estimated cost C particle-steps (...)" and returns 0, or prints
// every error, one per line, to stderr and returns 2.
int validate_study_command(const std::string& path);

// Per study in the store: counts by status, the estimated cost left (pending, interrupted and running runs, each
// counted to its max_strain) and every failed run with its reason. Returns 2 if there is no store at db_path (it
// is not created).
int status_command(const std::string& db_path);

// The single-core speed the cost estimates are converted to time with: what the kernel reaches on one core of a
// 2020s x86-64 machine for dense frictional scenes (sim/, measured with the quick study).
inline constexpr double kReferenceParticleStepsPerSecond = 1.0e7;

}  // namespace shearstudy
