// What a run ends as, seen by every room that reports on runs: the status names a run goes through and the record
// of a finished run. The store writes and reads them (engine/store/), the session fills them (engine/run/), and the
// study commands print them (study_text.h).
#pragma once

#include <array>
#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include "sim/quantities.h"

namespace shearstudy {

// The run statuses: the CHECK constraint of runs.status in schemas/results.sql.
namespace run_status {
inline constexpr std::string_view pending = "pending";
inline constexpr std::string_view running = "running";
inline constexpr std::string_view interrupted = "interrupted";
inline constexpr std::string_view done = "done";
inline constexpr std::string_view not_converged = "not_converged";
inline constexpr std::string_view failed = "failed";
}  // namespace run_status

// Steady-state statistics of one quantity of one run.
struct QuantityResult {
  double mean = 0;
  double standard_error = 0;
  double n_eff = 0;   // effectively independent samples
  double stddev = 0;  // standard deviation of the samples
};

// Everything a finished run stores, written in one transaction by ResultsStore::store_finished_run().
struct FinishedRun {
  std::int64_t run_id = 0;
  std::string status{run_status::done};  // done, or not_converged when max_strain came first
  double steady_state_start_strain = 0;
  double total_strain = 0;
  std::int64_t steps = 0;
  std::int64_t particle_count = 0;  // N
  double wall_packing_s = 0;
  double wall_shearing_s = 0;
  double energy_balance = 0;
  double energy_balance_err = 0;
  std::array<QuantityResult, kQuantityCount> quantities{};  // kQuantities order
  std::vector<Sample> samples;                               // thinned to kMaxSamplesPerRun (store.h) if longer
};

}  // namespace shearstudy
