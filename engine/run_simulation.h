// One run from parameters to measured quantities: pack, shear, sample every quantity at fixed strain
// intervals, check the steady-state rule in chunks, and stop when it holds (or at a fixed strain, or at the
// maximum strain). Shared by `shearstudy simulate` and the study engine. Knows nothing of SQLite or TBB.
#pragma once

#include <atomic>
#include <cstdint>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "engine/run_spec.h"
#include "engine/statistics.h"
#include "sim/quantities.h"
#include "sim/simulation.h"

namespace shearstudy {

// How a run ended.
enum class RunEnd {
  converged,      // the steady-state rule held
  max_strain,     // reached the maximum strain first: stored as not converged, with honest error bars
  fixed_strain,   // ran to the strain it was asked for (simulate --strain)
  interrupted,    // stopped on request; the last checkpoint holds its state
  failed,         // unstable (NaN or Inf) or could not be packed; see RunOutcome::error
};

struct RunOutcome {
  RunEnd end = RunEnd::failed;
  std::string error;                 // why it failed, one line
  std::vector<Sample> samples;       // every sample taken, in strain order
  SteadyStateAssessment assessment;  // cut, per-quantity estimates over [cut, end)
  Estimate energy_balance;           // (W - Gamma) / W over the steady part
  std::size_t particles = 0;
  std::int64_t steps = 0;
  double strain = 0.0;
  double packing_seconds = 0.0;
  double shearing_seconds = 0.0;
  PackingReport packing;
  EnergyLedger ledger;
};

// The state of a run in progress, enough to continue it bitwise: the simulation and its samples.
struct RunCheckpoint {
  std::string simulation_state;  // Simulation::save_state()
  std::vector<Sample> samples;
  double packing_seconds = 0.0;
  double shearing_seconds = 0.0;
  std::string serialize() const;
  static RunCheckpoint deserialize(const std::string& bytes);
};

struct RunControl {
  std::optional<double> fixed_strain;  // run exactly to this strain and assess, ignoring the stopping rule
  std::optional<RunCheckpoint> resume_from;
  // Called with a checkpoint every spec.checkpoint_interval_s of wall time (and when interrupted).
  std::function<void(const RunCheckpoint&)> on_checkpoint;
  // Called after every steady-state check with the current strain and the assessment (progress display).
  std::function<void(double strain, const SteadyStateAssessment&)> on_progress;
  const std::atomic<bool>* stop_requested = nullptr;  // checked between sampling chunks
};

// Runs one RunSpec. Never throws for a physical failure: a NaN, a blow-up or an unreachable packing come back
// as RunEnd::failed with the reason.
RunOutcome run_simulation(const RunSpec& spec, const RunControl& control = {});

// Steps per sample for a scene: sample_interval_strain in whole steps (at least one).
std::int64_t steps_per_sample(const RunSpec& spec, const Simulation& sim);

}  // namespace shearstudy
