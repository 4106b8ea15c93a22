// One run, from its job to its end event: the same code on every executor (the one-process flow graph's
// simulation node, each MPI rank's), so that a run ends, and is stored, the same way wherever it ran.
#pragma once

#include <atomic>
#include <cstddef>
#include <cstdint>
#include <functional>
#include <optional>
#include <span>

#include "engine/run/events.h"
#include "engine/run/run_simulation.h"
#include "engine/store/store.h"

namespace shearstudy {

// run_simulation, or what a test puts in its place.
using SimulateRun = std::function<RunOutcome(const RunSpec&, const RunControl&)>;

// Where a running run's events go as it reports them (its start, checkpoints and notes), in that order.
using RunReport = std::function<void(RunEvent)>;

// Where a running run's progress goes (strain, steady_state_progress); may be empty.
using RunProgress = std::function<void(std::size_t index, double strain, double steady)>;
// Where a running run's samples so far go at the same moments; may be empty.
using RunSamples = std::function<void(std::size_t index, std::span<const Sample> samples)>;

// Runs one job and returns its end event; never throws (a throwing simulation is a failed run). Not started
// when `stop` is already set; an interrupted run continues from job.checkpoint, or starts again if that cannot
// be read (slower, and the same results).
RunEvent execute_run(const RunJob& job, const SimulateRun& simulate, const std::atomic<bool>& stop,
                     const RunReport& report, const RunProgress& progress, const RunSamples& samples = {});

// What a run's outcome stores: converged is done, max_strain not_converged, the samples thinned by downsample().
// Nothing when the outcome lacks an estimate of some quantity (it cannot be stored as finished).
std::optional<FinishedRun> finished_run(std::int64_t run_id, const RunOutcome& outcome);

}  // namespace shearstudy
