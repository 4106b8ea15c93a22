// The study commands: `run` (a study file into the results store, resumable), `validate` (a study file's size
// and cost) and `status` (what a results store holds). engine/cli/main.cpp parses the command line and calls these;
// each returns the process exit status. A `run` is one study session (session.h) carried out by the oneTBB flow
// graph (flow_graph.h) or, under an MPI launcher, across MPI ranks (mpi_transport.h).
#pragma once

#include <atomic>
#include <cstdint>
#include <functional>
#include <optional>
#include <string>

#include "engine/run/run_options.h"
#include "engine/store/rows.h"

namespace shearstudy {

class ResultsStore;  // engine/store/store.h

// Runs a study: validates it (nothing is written when it is invalid), registers it and its runs in the store,
// marks runs a killed process left `running` as interrupted, and runs every pending and interrupted run
// (interrupted ones from their checkpoint), most expensive first, `threads` at once. Finished, not-converged and
// failed runs are skipped. SIGINT, SIGTERM, SIGUSR1, SIGHUP or SIGPIPE (engine/run/signals.h): running runs
// checkpoint and are marked interrupted, no new run starts, and the command returns 130; a second SIGINT, SIGTERM
// or SIGUSR1 exits the process at once with _exit(130).
int run_study_command(const RunCommandOptions& options);

int run_study_command(const RunCommandOptions& options, const StudyRunHooks& hooks);

#ifdef SHEARSTUDY_WITH_MPI
// The `run` command of a build with MPI (mpi_launch.cpp). Started by an MPI launcher with more than one process, it
// runs the study across them (engine/run/mpi_transport.h: run_study_across_ranks, with rank 0's --serve page bound
// here); not started by a launcher, or in a job of one process, it is run_study_command(options). Started by srun
// as one of several tasks but without an MPI launch environment (srun without --mpi=pmix), it refuses with exit
// status 2, since each task would otherwise run the whole study.
int run_study_command_mpi(const RunCommandOptions& options);
#endif

// Prints "NAME: R runs (P points x K replicas), estimated cost C particle-steps (...)" and returns 0, or prints
// every error, one per line, to stderr and returns 2.
int validate_study_command(const std::string& path);

// Per study in the store: counts by status, the estimated cost left (pending, interrupted and running runs, each
// counted to its max_strain), every failed run with its reason, the shard the database holds, and a warning when
// its runs come from more than one build. `build`: count only the runs whose last attempt that build made.
// Returns 2 if there is no store at db_path (it is not created) or no such build in it.
int status_command(const std::string& db_path, std::optional<std::int64_t> build = std::nullopt);

// "build 3 (shearstudy 0.1.0, source 4fc8ca0, GNU 12.2.0, -march=x86-64-v3, Release)"
std::string build_text(const BuildRow& build);

// Nothing when `build` is none or a build of the store; else the one-line refusal naming --build and the store's
// builds.
std::optional<std::string> unknown_build_problem(ResultsStore& store, std::optional<std::int64_t> build);

// The single-core speed the cost estimates are converted to time with: what the kernel reaches on one core of a
// 2020s x86-64 machine for dense frictional scenes (sim/, measured with the quick study).
inline constexpr double kReferenceParticleStepsPerSecond = 1.0e7;

}  // namespace shearstudy
