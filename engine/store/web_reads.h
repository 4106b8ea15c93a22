// The reads of the web status page and the report (engine/web): the runs of a study with their parameter columns
// and key results, one run's stored time series, and the runs' attempts. Plain structs out; the SQL is built here from the parameter table
// (engine/study/parameters.h) and the quantity list (sim/quantities.h), never from a request.
#pragma once

#include <cstdint>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include "engine/store/store.h"
#include "engine/study/parameters.h"
#include "sim/quantities.h"

namespace shearstudy {

// One runs column of a run parameter (a box has three), in the parameter table's order.
struct ParameterColumn {
  std::string name;                     // the SQL column: "C", "kstar", "restitution", "box_a", ...
  const RunParameter* parameter = nullptr;
  bool integer() const { return parameter->kind != ParameterKind::Number && parameter->kind != ParameterKind::Box; }
};
std::vector<ParameterColumn> parameter_column_list();

struct StoredRun {
  std::int64_t id = 0;
  std::int64_t study_id = 0;
  std::string status;
  std::string spec_json;
  std::string error;  // empty unless failed
  // One value per parameter_column_list() entry: integer columns (n_dt, seed, replica) as int64 in `integers`,
  // the others as doubles in `numbers`, at the same index (the other vector holds 0 there).
  std::vector<double> numbers;
  std::vector<std::int64_t> integers;
  std::optional<std::int64_t> N, steps;
  double total_strain = 0;               // NaN until a checkpoint or the end
  double steady_state_start_strain = 0;  // NaN until finished
  double max_strain = 0;
  double wall_shearing_s = 0;  // NaN until finished
  std::string started, finished;
  // Mean and standard error of each requested quantity: NaN where the run has no results row.
  std::vector<double> mean, err;
};

// The runs of one study (every study if none), by id, with the results of `quantities`.
std::vector<StoredRun> read_runs(ResultsStore& store, std::optional<std::int64_t> study_id,
                                 std::span<const Quantity> quantities);
std::optional<StoredRun> read_run(ResultsStore& store, std::int64_t run_id, std::span<const Quantity> quantities);

// A run's stored (downsampled) series: strain and one column per requested quantity, in sample order.
struct StoredSeries {
  std::vector<double> strain;
  std::vector<std::vector<double>> values;  // [quantity][sample], NaN for NULL
};
StoredSeries read_samples(ResultsStore& store, std::int64_t run_id, std::span<const Quantity> quantities);

// One attempt of a run (the run_attempts table): which build on which host ran it, from when to when (ended empty
// while it runs, or when its process was killed). The page's timeline and the report's provenance.
struct RunAttemptRow {
  std::int64_t run_id = 0, attempt = 0, build_id = 0;
  std::string host, started, ended;
};
// The attempts of the runs of one study, by start time (an empty list for a store without provenance tables).
std::vector<RunAttemptRow> read_attempts(ResultsStore& store, std::int64_t study_id);

// SQLite's pragma data_version: changes whenever another connection has committed to the file, so that a
// reader can keep what it computed from the data until then.
std::int64_t data_version(ResultsStore& store);

}  // namespace shearstudy
