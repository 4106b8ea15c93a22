// One run, from its job to its end event; see execute.h.
#include "engine/run/execute.h"

#include <chrono>
#include <cmath>
#include <exception>
#include <string>
#include <utility>

#include <fmt/format.h>

#include "engine/run/checkpoint.h"
#include "engine/run/clock.h"
#include "engine/run/progress.h"
#include "sim/simulation.h"

namespace shearstudy {

RunEvent execute_run(const RunJob& job, const SimulateRun& simulate, const std::atomic<bool>& stop,
                     const RunReport& report, const RunProgress& progress, const RunSamples& samples) {
  const std::size_t index = job.index;
  if (stop.load()) return RunNotStarted{index};
  const auto start = std::chrono::steady_clock::now();
  RunControl control;
  control.stop_requested = &stop;
  RunStarted started{index, std::nullopt};
  if (job.checkpoint) {
    try {
      control.resume_from = open_checkpoint(*job.checkpoint, job.spec);
      const std::vector<Sample>& samples = control.resume_from->samples;
      started.resumed_at = samples.empty() ? 0.0 : samples.back().strain;
    } catch (const std::exception& error) {
      report(RunNote{index, fmt::format("its checkpoint cannot be read ({}); it starts again", error.what())});
    }
  }
  report(started);
  try {
    const RunSpec& spec = job.spec;
    // Steps from strain: the kernel's strain is steps * dt * gammadot with gammadot = 1.
    const double dt = SceneConstants::of(spec.scene).contact.dt;
    control.on_checkpoint = [&report, index, dt](const RunCheckpoint& checkpoint) {
      const double strain = checkpoint.samples.empty() ? 0.0 : checkpoint.samples.back().strain;
      report(RunCheckpointed{index, strain, std::llround(strain / dt), checkpoint.serialize()});
    };
    if (progress)
      control.on_progress = [&progress, &spec, index](double strain, const SteadyStateAssessment& assessment) {
        progress(index, strain, steady_state_progress(assessment, spec.steady, strain));
      };
    if (samples) control.on_samples = [&samples, index](std::span<const Sample> so_far) { samples(index, so_far); };
    const RunOutcome outcome = simulate(spec, control);
    const double wall = seconds_since(start);
    switch (outcome.end) {
      case RunEnd::converged:
      case RunEnd::max_strain:
        if (std::optional<FinishedRun> run = finished_run(job.run_id, outcome))
          return RunFinished{index, std::move(*run), wall};
        return RunFailed{index, "internal error: the run ended without an estimate of every quantity", outcome.steps,
                         outcome.strain, wall};
      case RunEnd::interrupted: return RunInterrupted{index, outcome.strain, wall};
      case RunEnd::failed:
        return RunFailed{index, outcome.error.empty() ? "failed without a reason" : outcome.error, outcome.steps,
                         outcome.strain, wall};
      case RunEnd::fixed_strain: break;
    }
    return RunFailed{index, "internal error: the run stopped at a fixed strain", outcome.steps, outcome.strain, wall};
  } catch (const std::exception& error) {
    return RunFailed{index, fmt::format("exception: {}", error.what()), 0, 0.0, seconds_since(start)};
  } catch (...) {
    return RunFailed{index, "exception of unknown type", 0, 0.0, seconds_since(start)};
  }
}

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

}  // namespace shearstudy
