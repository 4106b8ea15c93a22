// The rows a study session writes to the results store and reads back: studies registered (or grown), their runs
// synced by identity, run status from pending to finished, checkpoints, a finished run's results and samples in
// one transaction, and the status counts.
#include "engine/store/store.h"

#include <algorithm>
#include <map>
#include <set>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "engine/store/provenance.h"
#include "engine/store/sqlite.h"
#include "engine/store/store_internal.h"
#include "engine/study/parameters.h"
#include "engine/study/study.h"

#ifndef SHEARSTUDY_VERSION
#define SHEARSTUDY_VERSION "unknown"
#endif

namespace shearstudy {

namespace {

constexpr const char* kNow = kSqlNow;

// Binds a run's parameter columns in the order of run_columns().
void bind_columns(Statement& statement, const RunSpec& run) {
  for (const RunParameter& p : run_parameters()) {
    if (!p.has_column()) continue;
    switch (p.kind) {
      case ParameterKind::Number: statement.bind(parameter_value(run, p)); break;
      case ParameterKind::Box:
        for (std::size_t side = 0; side < 3; ++side) statement.bind(parameter_value(run, p, side));
        break;
      case ParameterKind::Integer:
      case ParameterKind::Seed:
      case ParameterKind::Boolean: statement.bind(parameter_integer(run, p)); break;
    }
  }
}

std::string joined(const std::vector<std::string>& names) {
  std::string text;
  for (const std::string& name : names) text += (text.empty() ? "" : ", ") + name;
  return text;
}

std::string placeholders(int count) {
  std::string text;
  for (int i = 0; i < count; ++i) text += i ? ", ?" : "?";
  return text;
}

std::string canonical_in(const std::string& store_path, std::string_view what, const std::string& text) {
  try {
    return canonical_json(text);
  } catch (const StoreError& error) {
    throw StoreError(fmt::format("results store '{}': {} {}", store_path, what, error.what()));
  }
}

bool is_finished(std::string_view status) { return status == run_status::done || status == run_status::not_converged; }

}  // namespace

std::string differing_paths(const std::string& before, const std::string& after) {
  const auto patch = nlohmann::json::diff(nlohmann::json::parse(before), nlohmann::json::parse(after));
  std::vector<std::string> paths;
  for (const auto& operation : patch) {
    auto path = operation.at("path").get<std::string>();
    if (path.empty()) path.push_back('/');  // not = "/": GCC 12 warns falsely (-Wrestrict) once inlined
    if (std::find(paths.begin(), paths.end(), path) == paths.end()) paths.push_back(path);
  }
  constexpr std::size_t kShown = 5;
  std::string text;
  for (std::size_t i = 0; i < std::min(paths.size(), kShown); ++i) text += (i ? ", " : "") + paths[i];
  if (paths.size() > kShown) text += fmt::format(" and {} more", paths.size() - kShown);
  return text;
}

std::optional<StudyShard> shard_of_study(Database& db, std::int64_t study_id) {
  if (!table_exists(db, "shards")) return std::nullopt;
  auto select = db.prepare("select shard, shard_count from shards where study_id = ?");
  select.bind(study_id);
  if (!select.step()) return std::nullopt;
  return StudyShard{static_cast<int>(select.column_int64(0)), static_cast<int>(select.column_int64(1))};
}

std::string canonical_json(const std::string& json_text) {
  try {
    return nlohmann::json::parse(json_text).dump();
  } catch (const nlohmann::json::exception& error) {
    throw StoreError(fmt::format("is not valid JSON: {}", error.what()));
  }
}

std::vector<Sample> downsample(std::span<const Sample> samples, std::size_t max_rows) {
  if (samples.size() <= max_rows) return {samples.begin(), samples.end()};
  if (max_rows == 0) return {};
  if (max_rows == 1) return {samples.front()};
  // Index i * (n - 1) / (m - 1): strictly increasing because n > m, first 0 and last n - 1.
  std::vector<Sample> kept;
  kept.reserve(max_rows);
  const std::size_t last = samples.size() - 1;
  for (std::size_t i = 0; i < max_rows; ++i) kept.push_back(samples[i * last / (max_rows - 1)]);
  return kept;
}

std::string run_identity(const std::string& run_spec_json) {
  nlohmann::json run = nlohmann::json::parse(run_spec_json);
  // Wall-clock bookkeeping: when a run checkpoints changes none of its results.
  if (run.is_object()) run.erase("checkpoint_interval_s");
  return run.dump();
}

nlohmann::json comparable_base(const std::string& base_json) {
  nlohmann::json base = nlohmann::json::parse(base_json);
  if (base.is_object()) base.erase("checkpoint_interval_s");
  return base;
}

std::int64_t ResultsStore::register_study(const std::string& name, const std::string& spec_json,
                                          const std::string& base_json, const std::vector<RunSpec>& runs,
                                          const std::optional<StudyShard>& shard) {
  std::lock_guard lock(mutex_);
  const std::string spec = canonical_in(path(), "study spec", spec_json);
  const std::string base = canonical_in(path(), "study base settings", base_json);
  Transaction transaction(*db_);
  auto find = db_->prepare("select id, base, spec from studies where name = ?");
  find.bind(name);
  std::int64_t id = 0;
  if (find.step()) {
    id = find.column_int64(0);
    // The stored runs are compared with the study file below only once they are known to be what they say.
    check_stored_runs(*db_, id);
    const std::optional<StudyShard> stored_shard = shard_of_study(*db_, id);
    if (stored_shard && !shard)
      throw StoreError(fmt::format("results store '{}' holds shard {}/{} of study '{}': run it with --shard {}/{}, "
                                   "or fold the shards into one database with `shearstudy merge`",
                                   path(), stored_shard->index, stored_shard->count, name, stored_shard->index,
                                   stored_shard->count));
    if (shard && !stored_shard)
      throw StoreError(fmt::format("--shard: results store '{}' holds study '{}' as a whole, not as a shard: give "
                                   "each shard a database of its own (--db DIR/shard-{}.sqlite)",
                                   path(), name, shard->index));
    if (shard && *shard != *stored_shard)
      throw StoreError(fmt::format("--shard {}/{}: results store '{}' holds shard {}/{} of study '{}': give each "
                                   "shard a database of its own",
                                   shard->index, shard->count, path(), stored_shard->index, stored_shard->count,
                                   name));
    // The runs of a shard follow from the study's definition: another one would split them otherwise.
    if (shard && find.column_text(2) != spec)
      throw StoreError(fmt::format("--shard: results store '{}' holds shard {}/{} of another definition of study "
                                   "'{}' (the study file differs at {}): a shard's study file may not change; run "
                                   "the changed study into new shard databases",
                                   path(), shard->index, shard->count, name,
                                   differing_paths(find.column_text(2), spec)));
    const nlohmann::json stored_base = comparable_base(find.column_text(1)), new_base = comparable_base(base);
    // Compared as JSON values, so that 10000 and 1e4 are the same setting.
    if (stored_base != new_base)
      throw StoreError(fmt::format("results store '{}': study '{}' exists with other base settings (they differ at "
                                   "{}); to run these settings, give the study a new name or use a new results "
                                   "database",
                                   path(), name, differing_paths(stored_base.dump(), new_base.dump())));
    // Every stored run must still be one of the study's: a study file that drops or changes points would
    // leave runs behind that the stored definition no longer explains (and `status` would count both).
    std::set<std::string> now;
    for (const RunSpec& run : runs) now.insert(run_identity(run_spec_to_json(run).dump()));
    std::size_t dropped = 0;
    std::string first;
    auto stored = db_->prepare("select id, spec from runs where study_id = ? order by id");
    stored.bind(id);
    while (stored.step()) {
      const std::string spec_text = stored.column_text(1);
      if (now.contains(run_identity(spec_text))) continue;
      if (dropped++ == 0) {
        first = spec_text;
        try {
          first = describe_run(run_spec_from_json(nlohmann::json::parse(spec_text)));
        } catch (const std::exception&) {
        }
        first = fmt::format("run {}: {}", stored.column_int64(0), first);
      }
    }
    if (dropped > 0)
      throw StoreError(fmt::format("results store '{}': study '{}' holds {} run(s) that this study file no longer "
                                   "has (the first: {}); a stored study may grow but keep its points and replicas: "
                                   "add them back, or give the changed study a new name or another database",
                                   path(), name, dropped, first));
    db_->prepare(std::string("update studies set spec = ?, base = ?, updated = ") + kNow + " where id = ?")
        .bind(spec)
        .bind(base)
        .bind(id)
        .run();
  } else {
    db_->prepare("insert into studies (name, spec, base, code_version) values (?, ?, ?, ?)")
        .bind(name)
        .bind(spec)
        .bind(base)
        .bind(SHEARSTUDY_VERSION)
        .run();
    id = db_->last_insert_rowid();
    if (shard) {
      if (shard->index < 1 || shard->index > shard->count)
        throw StoreError(fmt::format("--shard: expected I/N with 1 <= I <= N, got {}/{}", shard->index, shard->count));
      db_->prepare("insert into shards (study_id, shard, shard_count) values (?, ?, ?)")
          .bind(id)
          .bind(shard->index)
          .bind(shard->count)
          .run();
    }
  }
  transaction.commit();
  return id;
}

std::optional<std::int64_t> ResultsStore::find_study(const std::string& name) {
  std::lock_guard lock(mutex_);
  auto find = db_->prepare("select id from studies where name = ?");
  find.bind(name);
  if (!find.step()) return std::nullopt;
  return find.column_int64(0);
}

std::vector<ResultsStore::RunRow> ResultsStore::sync_runs(std::int64_t study_id,
                                                          const std::vector<std::string>& run_spec_jsons,
                                                          std::span<const RunSpec> runs) {
  if (run_spec_jsons.size() != runs.size())
    throw std::invalid_argument(
        fmt::format("sync_runs: {} run specs but {} runs", run_spec_jsons.size(), runs.size()));
  std::lock_guard lock(mutex_);
  Transaction transaction(*db_);
  auto insert = db_->prepare(fmt::format(
      "insert into runs (study_id, spec, {}) values ({}) on conflict (study_id, spec) do nothing",
      joined(run_columns()), placeholders(static_cast<int>(run_columns().size()) + 2)));
  auto find = db_->prepare("select id, status from runs where study_id = ? and spec = ?");
  // The stored runs by run_identity(): a run given with another checkpoint interval is the stored run.
  std::map<std::string, RunRow> stored;
  {
    auto all = db_->prepare("select id, status, spec from runs where study_id = ? order by id");
    all.bind(study_id);
    while (all.step())
      stored.try_emplace(run_identity(all.column_text(2)), RunRow{all.column_int64(0), all.column_text(1), all.column_text(2)});
  }
  std::vector<RunRow> rows;
  rows.reserve(run_spec_jsons.size());
  for (std::size_t i = 0; i < run_spec_jsons.size(); ++i) {
    const std::string spec = canonical_in(path(), "run spec", run_spec_jsons[i]);
    if (const auto known = stored.find(run_identity(spec)); known != stored.end()) {
      rows.push_back(known->second);
      continue;
    }
    insert.reset().bind(study_id).bind(spec);
    bind_columns(insert, runs[i]);
    insert.run();
    find.reset().bind(study_id).bind(spec);
    if (!find.step()) db_->fail("the run just inserted is not there");
    rows.push_back({find.column_int64(0), find.column_text(1), spec});
  }
  transaction.commit();
  return rows;
}

std::vector<ResultsStore::RunRow> ResultsStore::runs_of_study(std::int64_t study_id) {
  std::lock_guard lock(mutex_);
  auto select = db_->prepare("select id, status, spec from runs where study_id = ? order by id");
  select.bind(study_id);
  std::vector<RunRow> rows;
  while (select.step()) rows.push_back({select.column_int64(0), select.column_text(1), select.column_text(2)});
  return rows;
}

namespace {

// After an update that changed no row: says why, naming the run.
[[noreturn]] void explain_unchanged_run(Database& db, std::int64_t run_id, std::string_view action) {
  auto status = db.prepare("select status from runs where id = ?");
  status.bind(run_id);
  if (!status.step()) throw StoreError(fmt::format("results store '{}': run {} does not exist", db.path(), run_id));
  throw StoreError(fmt::format("results store '{}': cannot {} run {}: it is already {}", db.path(), action, run_id,
                               status.column_text(0)));
}

// The end of a run's last attempt, as it is stored as finished, failed or interrupted.
void end_attempt(Database& db, std::int64_t run_id) {
  db.prepare(std::string("update run_attempts set ended = ") + kNow +
             " where run_id = ? and attempt = (select max(attempt) from run_attempts where run_id = ?)")
      .bind(run_id)
      .bind(run_id)
      .run();
}

}  // namespace

void ResultsStore::mark_running(std::int64_t run_id) {
  std::lock_guard lock(mutex_);
  Transaction transaction(*db_);
  db_->prepare(std::string("update runs set status = 'running', error = null, started = coalesce(started, ") + kNow +
              ") where id = ? and status not in ('done', 'not_converged')")
      .bind(run_id)
      .run();
  if (db_->changes() == 0) explain_unchanged_run(*db_, run_id, "start");
  db_->prepare(std::string("insert into run_attempts (run_id, attempt, build_id, host, started) values (?, "
                           "(select coalesce(max(attempt), 0) + 1 from run_attempts where run_id = ?), ?, ?, ") +
               kNow + ")")
      .bind(run_id)
      .bind(run_id)
      .bind(build_id())
      .bind(this_host())
      .run();
  transaction.commit();
}

void ResultsStore::mark_interrupted(std::int64_t run_id) {
  std::lock_guard lock(mutex_);
  Transaction transaction(*db_);
  db_->prepare("update runs set status = 'interrupted' where id = ? and status = 'running'").bind(run_id).run();
  if (db_->changes() > 0) end_attempt(*db_, run_id);
  transaction.commit();
}

std::int64_t ResultsStore::build_id() {
  const BuildInfo& build = this_build();
  db_->prepare("insert into builds (version, source, compiler, march, build_type) values (?, ?, ?, ?, ?) "
               "on conflict do nothing")
      .bind(build.version)
      .bind(build.source)
      .bind(build.compiler)
      .bind(build.march)
      .bind(build.build_type)
      .run();
  auto find = db_->prepare(
      "select id from builds where version = ? and source = ? and compiler = ? and march = ? and build_type = ?");
  find.bind(build.version).bind(build.source).bind(build.compiler).bind(build.march).bind(build.build_type);
  if (!find.step()) db_->fail("the build just inserted is not there");
  return find.column_int64(0);
}

bool ResultsStore::has_provenance() { return table_exists(*db_, "run_attempts"); }

std::int64_t ResultsStore::recover_stale_runs(std::int64_t study_id) {
  std::lock_guard lock(mutex_);
  db_->prepare("update runs set status = 'interrupted' where study_id = ? and status = 'running'")
      .bind(study_id)
      .run();
  return db_->changes();
}

void ResultsStore::save_checkpoint(std::int64_t run_id, double strain, std::int64_t steps,
                                   std::span<const std::byte> state) {
  std::lock_guard lock(mutex_);
  Transaction transaction(*db_);
  db_->prepare(std::string("insert into checkpoints (run_id, strain, steps, state, updated) values (?, ?, ?, ?, ") +
              kNow +
              ") on conflict (run_id) do update set strain = excluded.strain, steps = excluded.steps, "
              "state = excluded.state, updated = excluded.updated")
      .bind(run_id)
      .bind(strain)
      .bind(steps)
      .bind(state)
      .run();
  db_->prepare("update runs set total_strain = ?, steps = ? where id = ?").bind(strain).bind(steps).bind(run_id).run();
  transaction.commit();
}

std::optional<Checkpoint> ResultsStore::load_checkpoint(std::int64_t run_id) {
  std::lock_guard lock(mutex_);
  auto select = db_->prepare("select strain, steps, state, updated from checkpoints where run_id = ?");
  select.bind(run_id);
  if (!select.step()) return std::nullopt;
  return Checkpoint{select.column_double(0), select.column_int64(1), select.column_blob(2), select.column_text(3)};
}

void ResultsStore::delete_checkpoint(std::int64_t run_id) {
  std::lock_guard lock(mutex_);
  db_->prepare("delete from checkpoints where run_id = ?").bind(run_id).run();
}

void ResultsStore::store_finished_run(const FinishedRun& run) {
  if (!is_finished(run.status))
    throw StoreError(fmt::format("results store '{}': run {} cannot be stored as finished with status '{}'", path(),
                                 run.run_id, run.status));
  const std::vector<Sample> thinned = run.samples.size() > kMaxSamplesPerRun
                                          ? downsample(run.samples, kMaxSamplesPerRun)
                                          : std::vector<Sample>();
  const std::vector<Sample>& samples = run.samples.size() > kMaxSamplesPerRun ? thinned : run.samples;
  // A database deleted under a running study takes every later result with it: stop at the first.
  if (const std::string lost = lost_file_problem(); !lost.empty()) throw StoreError(lost);

  std::lock_guard lock(mutex_);
  Transaction transaction(*db_);
  db_->prepare(std::string("update runs set status = ?, error = null, steady_state_start_strain = ?, "
                          "total_strain = ?, steps = ?, N = ?, wall_packing_s = ?, wall_shearing_s = ?, "
                          "energy_balance = ?, energy_balance_err = ?, code_version = ?, finished = ") +
              kNow + " where id = ?")
      .bind(run.status)
      .bind(run.steady_state_start_strain)
      .bind(run.total_strain)
      .bind(run.steps)
      .bind(run.particle_count)
      .bind(run.wall_packing_s)
      .bind(run.wall_shearing_s)
      .bind(run.energy_balance)
      .bind(run.energy_balance_err)
      .bind(SHEARSTUDY_VERSION)
      .bind(run.run_id)
      .run();
  if (db_->changes() == 0) explain_unchanged_run(*db_, run.run_id, "finish");

  db_->prepare("delete from results where run_id = ?").bind(run.run_id).run();
  auto result = db_->prepare("insert into results (run_id, quantity, mean, stderr, n_eff, stddev) values (?, ?, ?, ?, ?, ?)");
  for (std::size_t i = 0; i < kQuantityCount; ++i) {
    const QuantityResult& q = run.quantities[i];
    result.reset().bind(run.run_id).bind(kQuantities[i].name).bind(q.mean).bind(q.standard_error).bind(q.n_eff);
    result.bind(q.stddev).run();
  }

  db_->prepare("delete from samples where run_id = ?").bind(run.run_id).run();
  std::string columns = "run_id, sample_index, strain";
  for (const auto& info : kQuantities) columns += fmt::format(", {}", info.name);
  auto sample = db_->prepare(
      fmt::format("insert into samples ({}) values ({})", columns, placeholders(3 + static_cast<int>(kQuantityCount))));
  for (std::size_t i = 0; i < samples.size(); ++i) {
    sample.reset().bind(run.run_id).bind(i).bind(samples[i].strain);
    for (double value : samples[i].values) sample.bind(value);
    sample.run();
  }

  db_->prepare("delete from checkpoints where run_id = ?").bind(run.run_id).run();
  end_attempt(*db_, run.run_id);
  transaction.commit();
}

void ResultsStore::store_failed_run(std::int64_t run_id, const std::string& reason, std::int64_t steps,
                                    double strain) {
  std::lock_guard lock(mutex_);
  Transaction transaction(*db_);
  db_->prepare(std::string("update runs set status = 'failed', error = ?, steps = ?, total_strain = ?, finished = ") +
              kNow + " where id = ? and status not in ('done', 'not_converged')")
      .bind(reason)
      .bind(steps)
      .bind(strain)
      .bind(run_id)
      .run();
  if (db_->changes() == 0) explain_unchanged_run(*db_, run_id, "fail");
  end_attempt(*db_, run_id);
  transaction.commit();
}

std::vector<StudyStatus> ResultsStore::study_status(std::optional<std::int64_t> build) {
  std::lock_guard lock(mutex_);
  std::vector<StudyStatus> studies;
  auto study = db_->prepare("select id, name, created, code_version from studies order by id");
  while (study.step())
    studies.push_back({study.column_int64(0), study.column_text(1), study.column_text(2), study.column_text(3), {}, {},
                       {}, {}});

  const bool provenance = has_provenance();
  // A store without provenance tables has no run of any build.
  const std::string of_build =
      !build ? "" : provenance ? " and id in (select run_id from run_builds where build_id = ?)" : " and 0";
  auto counts = db_->prepare("select status, count(*) from runs where study_id = ?" + of_build + " group by status");
  auto failures = db_->prepare("select id, spec, coalesce(error, '') from runs where study_id = ? and status = 'failed'" +
                               of_build + " order by id");
  std::optional<Statement> builds;
  if (provenance)
    builds.emplace(db_->prepare(
        "select b.id, b.version, b.source, b.compiler, b.march, b.build_type, count(*) from run_builds rb "
        "join runs r on r.id = rb.run_id join builds b on b.id = rb.build_id where r.study_id = ? "
        "group by b.id order by b.id"));
  for (StudyStatus& s : studies) {
    s.shard = shard_of_study(*db_, s.id);
    if (builds) {
      builds->reset().bind(s.id);
      while (builds->step())
        s.builds.push_back({builds->column_int64(0), builds->column_text(1), builds->column_text(2),
                            builds->column_text(3), builds->column_text(4), builds->column_text(5),
                            builds->column_int64(6)});
    }
    counts.reset().bind(s.id);
    if (build && provenance) counts.bind(*build);
    while (counts.step()) {
      const std::string status = counts.column_text(0);
      const std::int64_t n = counts.column_int64(1);
      if (status == run_status::pending) s.counts.pending = n;
      else if (status == run_status::running) s.counts.running = n;
      else if (status == run_status::interrupted) s.counts.interrupted = n;
      else if (status == run_status::done) s.counts.done = n;
      else if (status == run_status::not_converged) s.counts.not_converged = n;
      else if (status == run_status::failed) s.counts.failed = n;
    }
    failures.reset().bind(s.id);
    if (build && provenance) failures.bind(*build);
    while (failures.step()) s.failures.push_back({failures.column_int64(0), failures.column_text(1), failures.column_text(2)});
  }
  return studies;
}

std::vector<BuildRow> ResultsStore::builds() {
  std::lock_guard lock(mutex_);
  std::vector<BuildRow> rows;
  if (!has_provenance()) return rows;
  auto select = db_->prepare(
      "select b.id, b.version, b.source, b.compiler, b.march, b.build_type, "
      "(select count(*) from run_builds rb where rb.build_id = b.id) from builds b order by b.id");
  while (select.step())
    rows.push_back({select.column_int64(0), select.column_text(1), select.column_text(2), select.column_text(3),
                    select.column_text(4), select.column_text(5), select.column_int64(6)});
  return rows;
}

}  // namespace shearstudy
