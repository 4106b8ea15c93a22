// The reads of the web status page; see web_reads.h.
#include "engine/store/web_reads.h"

#include "engine/store/sqlite.h"

#include <cmath>
#include <limits>
#include <map>

#include <fmt/format.h>

namespace shearstudy {

namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

// The runs columns every StoredRun reads, before the parameter columns.
constexpr const char* kRunColumns =
    "r.id, r.study_id, r.status, r.spec, coalesce(r.error, ''), r.N, r.steps, r.total_strain, "
    "r.steady_state_start_strain, r.max_strain, r.wall_shearing_s, coalesce(r.started, ''), coalesce(r.finished, '')";
constexpr int kFirstParameterColumn = 13;

std::string select_runs(const std::string& where) {
  std::string sql = std::string("select ") + kRunColumns;
  for (const ParameterColumn& c : parameter_column_list()) sql += ", r." + c.name;
  return sql + " from runs r " + where + " order by r.id";
}

StoredRun run_of_row(Statement& s, std::span<const ParameterColumn> columns, std::size_t quantities) {
  StoredRun run;
  run.id = s.column_int64(0);
  run.study_id = s.column_int64(1);
  run.status = s.column_text(2);
  run.spec_json = s.column_text(3);
  run.error = s.column_text(4);
  if (!s.column_is_null(5)) run.N = s.column_int64(5);
  if (!s.column_is_null(6)) run.steps = s.column_int64(6);
  run.total_strain = s.column_double(7);
  run.steady_state_start_strain = s.column_double(8);
  run.max_strain = s.column_double(9);
  run.wall_shearing_s = s.column_double(10);
  run.started = s.column_text(11);
  run.finished = s.column_text(12);
  for (std::size_t i = 0; i < columns.size(); ++i) {
    const int at = kFirstParameterColumn + static_cast<int>(i);
    run.numbers.push_back(columns[i].integer() ? 0.0 : s.column_double(at));
    run.integers.push_back(columns[i].integer() ? s.column_int64(at) : 0);
  }
  run.mean.assign(quantities, kNaN);
  run.err.assign(quantities, kNaN);
  return run;
}

// Fills mean and err of `runs` (by id) from the results rows of the runs `where` selects.
void add_results(Database& db, std::vector<StoredRun>& runs, const std::string& where,
                 std::optional<std::int64_t> bound, std::span<const Quantity> quantities) {
  if (quantities.empty() || runs.empty()) return;
  std::map<std::int64_t, std::size_t> by_id;
  for (std::size_t i = 0; i < runs.size(); ++i) by_id[runs[i].id] = i;
  std::map<std::string, std::size_t, std::less<>> position;
  std::string names;
  for (std::size_t q = 0; q < quantities.size(); ++q) {
    position[std::string(quantity_name(quantities[q]))] = q;
    names += fmt::format("{}'{}'", names.empty() ? "" : ", ", quantity_name(quantities[q]));
  }
  auto select = db.prepare(fmt::format("select q.run_id, q.quantity, q.mean, q.stderr from results q join runs r on "
                                       "r.id = q.run_id {} and q.quantity in ({})",
                                       where.empty() ? "where 1" : where, names));
  if (bound) select.bind(*bound);
  while (select.step()) {
    const auto run = by_id.find(select.column_int64(0));
    const auto q = position.find(select.column_text(1));
    if (run == by_id.end() || q == position.end()) continue;
    runs[run->second].mean[q->second] = select.column_double(2);
    runs[run->second].err[q->second] = select.column_double(3);
  }
}

}  // namespace

std::vector<ParameterColumn> parameter_column_list() {
  std::vector<ParameterColumn> columns;
  for (const RunParameter& p : run_parameters())
    for (std::string& name : parameter_columns(p)) columns.push_back({std::move(name), &p});
  return columns;
}

std::vector<StoredRun> read_runs(ResultsStore& store, std::optional<std::int64_t> study_id,
                                 std::span<const Quantity> quantities) {
  std::lock_guard lock(store.mutex_);
  Database& db = *store.db_;
  const std::vector<ParameterColumn> columns = parameter_column_list();
  const std::string where = study_id ? "where r.study_id = ?" : "";
  auto select = db.prepare(select_runs(where));
  if (study_id) select.bind(*study_id);
  std::vector<StoredRun> runs;
  while (select.step()) runs.push_back(run_of_row(select, columns, quantities.size()));
  add_results(db, runs, where, study_id, quantities);
  return runs;
}

std::optional<StoredRun> read_run(ResultsStore& store, std::int64_t run_id, std::span<const Quantity> quantities) {
  std::lock_guard lock(store.mutex_);
  Database& db = *store.db_;
  const std::vector<ParameterColumn> columns = parameter_column_list();
  auto select = db.prepare(select_runs("where r.id = ?"));
  select.bind(run_id);
  if (!select.step()) return std::nullopt;
  std::vector<StoredRun> runs{run_of_row(select, columns, quantities.size())};
  add_results(db, runs, "where r.id = ?", run_id, quantities);
  return std::move(runs.front());
}

StoredSeries read_samples(ResultsStore& store, std::int64_t run_id, std::span<const Quantity> quantities) {
  std::lock_guard lock(store.mutex_);
  Database& db = *store.db_;
  std::string sql = "select strain";
  for (Quantity q : quantities) sql += fmt::format(", {}", quantity_name(q));
  sql += " from samples where run_id = ? order by sample_index";
  auto select = db.prepare(sql);
  select.bind(run_id);
  StoredSeries series;
  series.values.resize(quantities.size());
  while (select.step()) {
    series.strain.push_back(select.column_double(0));
    for (std::size_t q = 0; q < quantities.size(); ++q)
      series.values[q].push_back(select.column_double(static_cast<int>(q) + 1));
  }
  return series;
}

std::vector<RunAttemptRow> read_attempts(ResultsStore& store, std::int64_t study_id) {
  std::lock_guard lock(store.mutex_);
  Database& db = *store.db_;
  std::vector<RunAttemptRow> attempts;
  auto has_table = db.prepare("select count(*) from sqlite_schema where type = 'table' and name = 'run_attempts'");
  if (!has_table.step() || has_table.column_int64(0) == 0) return attempts;
  auto select = db.prepare(
      "select a.run_id, a.attempt, a.build_id, a.host, a.started, coalesce(a.ended, '') from run_attempts a "
      "join runs r on r.id = a.run_id where r.study_id = ? order by a.started, a.run_id, a.attempt");
  select.bind(study_id);
  while (select.step())
    attempts.push_back({select.column_int64(0), select.column_int64(1), select.column_int64(2), select.column_text(3),
                        select.column_text(4), select.column_text(5)});
  return attempts;
}

std::int64_t data_version(ResultsStore& store) {
  std::lock_guard lock(store.mutex_);
  Database& db = *store.db_;
  auto select = db.prepare("pragma data_version");
  return select.step() ? select.column_int64(0) : 0;
}

}  // namespace shearstudy
