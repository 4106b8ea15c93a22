// The rows the results store reads out for the analyses: plain data, no SQL. engine/analysis/ works on these;
// ResultsStore (engine/store/store.h) returns them, so that no other room needs a table's name or a query.
#pragma once

#include <array>
#include <cstdint>
#include <limits>
#include <string>
#include <string_view>

#include "engine/study/run_record.h"  // run_status
#include "engine/study/run_spec.h"
#include "sim/quantities.h"

namespace shearstudy {

// Which slice of its study a database holds (`run --shard I/N`; schemas/results.sql, table shards).
struct StudyShard {
  int index = 1;  // I, 1-based
  int count = 1;  // N
  bool operator==(const StudyShard&) const = default;
};

// One build of shearstudy that ran runs (table builds), with how many runs it finished or last ran.
struct BuildRow {
  std::int64_t id = 0;
  std::string version, source, compiler, march, build_type;
  std::int64_t runs = 0;  // the runs (of one study, or every study) whose last attempt this build made
};

// One registered study.
struct StudyRow {
  std::int64_t id = 0;
  std::string name;
  std::string spec;  // the study file, canonical JSON
  std::string base;  // its base settings, JSON
};

// One finished run (done or not_converged) as the summary view gives it: what the analyses combine into grid
// points.
struct RunSummary {
  std::int64_t study_id = 0;
  std::string study;
  std::string status;
  RunSpec params;                              // the point columns; every other field at its default
  std::array<double, kQuantityCount> mean{};  // kQuantities order; NaN where the run has no value
  std::array<double, kQuantityCount> err{};   // their standard errors (NaN where NULL)
};

// What one finished run cost, with the point it belongs to.
struct RunCost {
  std::int64_t study_id = 0;
  RunSpec params;  // the point columns; every other field at its default
  double particle_count = 0.0;  // N
  double steps = 0.0;
  double total_strain = 0.0;
  double wall_packing_s = 0.0;
  double wall_shearing_s = 0.0;
};

// The energy balance (W - Gamma) / W of one run that has one (a finished run), with what names the run.
struct RunEnergyBalance {
  std::int64_t run_id = 0;
  std::int64_t study_id = 0;
  std::string study;
  std::string status;
  RunSpec params;  // the point columns and the replica; every other field at its default
  double balance = std::numeric_limits<double>::quiet_NaN();
  double err = std::numeric_limits<double>::quiet_NaN();
};

}  // namespace shearstudy
