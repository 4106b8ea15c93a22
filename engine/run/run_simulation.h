// One run from parameters to measured quantities: pack, shear, sample every quantity at fixed strain
// intervals, check the steady-state rule in chunks, and stop when it holds (or at a fixed strain, or at the
// maximum strain). Shared by `shearstudy simulate` and the study engine. Knows nothing of SQLite or TBB.
#pragma once

#include <atomic>
#include <cstdint>
#include <functional>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include "engine/run/checkpoint.h"
#include "engine/study/run_spec.h"
#include "engine/run/statistics.h"
#include "sim/quantities.h"
#include "sim/simulation.h"

namespace shearstudy {

// How a run ended.
enum class RunEnd {
  converged,      // the steady-state rule held
  max_strain,     // reached the maximum strain first: stored as not converged, with honest error bars
  fixed_strain,   // ran to the strain it was asked for (simulate --strain)
  interrupted,    // stopped on request; the last checkpoint holds its state
  failed,         // unstable (NaN or Inf, or the energy ledger blown open) or could not be packed; see error
};

// The energy-ledger check run after every sample: a run whose |E(t) - E(0) - integral (W - Gamma) dt| exceeds
// kUnstableLedgerFraction of the largest energy it has handled (work input, dissipation, E(t), E(0)) has gone
// numerically unstable and is stopped as failed, with the step. The threshold keeps a factor 10 from what
// healthy and unstable runs reach (docs/model.md, "The stability thresholds").
inline constexpr double kHealthyLedgerFraction = 0.05;
inline constexpr double kUnstableLedgerFraction = 0.5;

// How far the energy ledger is open at a sample: |E(t) - E(0) - integral (W - Gamma) dt| over the largest energy
// the run has handled. In a healthy run the remainder is the integrator's O(dt^2) error; an unstable
// integration opens it long before anything becomes NaN: a dense, strongly damped flow below the minimum n_dt
// books 130 times its work input as dissipation while E(t) stays bounded, and a time step too large for the
// stiffest modes pumps in energy that no work paid for.
double ledger_open_fraction(const Sample& s, const EnergyLedger& ledger);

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

struct RunControl {
  std::optional<double> fixed_strain;  // run exactly to this strain and assess, ignoring the stopping rule
  // A checkpoint of this run (open_checkpoint() verifies a stored one); one of another run fails the run.
  std::optional<RunCheckpoint> resume_from;
  // Called with a checkpoint every spec.checkpoint_interval_s of wall time (and when interrupted).
  std::function<void(const RunCheckpoint&)> on_checkpoint;
  // Called after every steady-state check with the current strain and the assessment (progress display).
  std::function<void(double strain, const SteadyStateAssessment&)> on_progress;
  // Called right after on_progress with every sample so far (the live curves of `run --serve`); may be empty.
  std::function<void(std::span<const Sample> samples)> on_samples;
  const std::atomic<bool>* stop_requested = nullptr;  // checked between sampling chunks
};

// Runs one RunSpec. Never throws for a physical failure: a NaN, a blow-up or an unreachable packing come back
// as RunEnd::failed with the reason.
RunOutcome run_simulation(const RunSpec& spec, const RunControl& control = {});

// Steps per sample for a scene: sample_interval_strain in whole steps (at least one).
std::int64_t steps_per_sample(const RunSpec& spec, const Simulation& sim);

}  // namespace shearstudy
