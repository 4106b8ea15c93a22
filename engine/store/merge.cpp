// `shearstudy merge`: the shard databases of one study (run --shard) folded into one results store (merge_shards
// in store.h). Every shard is checked before the target is touched, and nothing stored in one is trusted: the
// target is then changed in one transaction (an existing one) or built beside itself and renamed into place.
#include <fcntl.h>
#include <sys/stat.h>
#include <fmt/format.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <bit>
#include <cerrno>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <map>
#include <memory>
#include <nlohmann/json.hpp>
#include <set>

#include "engine/store/sqlite.h"
#include "engine/store/store.h"
#include "engine/store/store_internal.h"
#include "engine/store/writer_lock.h"
#include "engine/study/parameters.h"
#include "engine/study/study.h"

namespace shearstudy {

namespace {

// The runs columns that say how a run went, copied from the row a merge keeps; the parameter columns, spec and
// created say what the run is and come with the row when it is new to the target.
constexpr std::array<std::string_view, 13> kOutcomeColumns = {
    "status", "error", "N", "steps", "total_strain", "steady_state_start_strain", "wall_packing_s",
    "wall_shearing_s", "energy_balance", "energy_balance_err", "code_version", "started", "finished"};
// Those compared when a run finished in two places: not the wall times, timestamps and version, which equal
// results from two machines need not share (tools/compare-databases.sh skips the same wall-clock columns).
constexpr std::array<std::string_view, 7> kComparedColumns = {
    "status", "N", "steps", "total_strain", "steady_state_start_strain", "energy_balance", "energy_balance_err"};

std::string column_list(auto&& names, std::string_view prefix = "") {
  std::string text;
  for (const auto& name : names) text += fmt::format("{}{}{}", text.empty() ? "" : ", ", prefix, name);
  return text;
}

bool is_finished(std::string_view status) { return status == run_status::done || status == run_status::not_converged; }

// What a database holds of one run, for choosing the row the target keeps.
struct RunState {
  std::int64_t id = 0;
  std::string status;
  std::optional<std::int64_t> checkpoint_steps;  // the steps of its checkpoint, if it has one
};

// The precedence of a run's row: finished 3, failed 2, unfinished with a checkpoint 1, else (pending, or
// interrupted with nothing to continue from) 0.
int rank_of(const RunState& run) {
  if (is_finished(run.status)) return 3;
  if (run.status == run_status::failed) return 2;
  return run.checkpoint_steps ? 1 : 0;
}

// Whether `candidate` should replace `kept`: a higher rank, or a checkpoint further on. Ties keep `kept`.
bool supersedes(const RunState& candidate, const RunState& kept) {
  const int a = rank_of(candidate), b = rank_of(kept);
  if (a != b) return a > b;
  return a == 1 && *candidate.checkpoint_steps > *kept.checkpoint_steps;
}

// One shard database, read and checked.
struct Shard {
  std::string path;
  std::unique_ptr<ResultsStore> store;  // read-only
  Database* db = nullptr;
  std::int64_t study_id = 0;
  std::string name, spec, base;
  StudyShard shard;
  std::vector<std::string> order;        // run identities by run id
  std::map<std::string, RunState> runs;  // by run identity
};

// Everything merge relies on in one shard, never trusting what is stored: pragma integrity_check, the schema version
// with the shard table, one study with its shard row and a valid definition, every run of that definition there
// once, and every run what it says (check_stored_runs: its spec and columns, a finished run's results and samples
// complete and its results the means of its samples). Throws StoreError naming the file.
void check_shard(Shard& s, int schema_version) {
  Database& db = *s.db;
  const auto refuse = [&](const std::string& why) { return StoreError(fmt::format("shard '{}' {}", s.path, why)); };
  {
    auto check = db.prepare("pragma integrity_check(1)");
    if (!check.step() || check.column_text(0) != "ok")
      throw refuse(
          "is damaged (pragma integrity_check): merge nothing from it; run its shard again into a new "
          "database");
  }
  {
    auto version = db.prepare("pragma user_version");
    version.step();
    if (version.column_int64(0) != schema_version || !table_exists(db, "shards"))
      throw refuse(
          fmt::format("has schema version {}, not {}: it is not a shard database of this shearstudy (`run "
                      "--shard I/N` makes one)",
                      version.column_int64(0), schema_version));
  }
  {
    auto studies = db.prepare("select id, name, spec, base from studies order by id");
    int count = 0;
    while (studies.step()) {
      if (count++ > 0) throw refuse("holds more than one study: a shard database holds one shard of one study");
      s.study_id = studies.column_int64(0);
      s.name = studies.column_text(1);
      s.spec = studies.column_text(2);
      s.base = studies.column_text(3);
    }
    if (count == 0) throw refuse("holds no study");
  }
  const std::optional<StudyShard> shard = shard_of_study(db, s.study_id);
  if (!shard)
    throw refuse(
        fmt::format("holds study '{}' as a whole, not a shard of it (`run --shard I/N` makes shards)", s.name));
  if (shard->index < 1 || shard->index > shard->count)
    throw refuse(fmt::format("records shard {}/{}, which is no shard", shard->index, shard->count));
  s.shard = *shard;

  // The definition the shard's runs must be: its stored study file, expanded again.
  std::set<std::string> defined;
  try {
    StudyParseResult parsed = parse_study(nlohmann::json::parse(s.spec));
    if (!parsed.study)
      throw refuse(fmt::format("stores a study definition that is not valid ({})", parsed.errors.front().to_string()));
    if (parsed.study->name != s.name)
      throw refuse(fmt::format("stores study '{}' under the name '{}'", parsed.study->name, s.name));
    for (const RunSpec& run : parsed.study->runs) defined.insert(run_identity(run_spec_to_json(run).dump()));
  } catch (const nlohmann::json::exception& error) {
    throw refuse(fmt::format("stores a study definition that is not JSON ({})", error.what()));
  }

  // Every run what it says (its spec, its columns, its results and samples complete and the results theirs).
  check_stored_runs(db, s.study_id, true);

  std::map<std::int64_t, std::int64_t> checkpoints;
  {
    auto select =
        db.prepare("select c.run_id, c.steps from checkpoints c join runs r on r.id = c.run_id where r.study_id = ?");
    select.bind(s.study_id);
    while (select.step()) checkpoints[select.column_int64(0)] = select.column_int64(1);
  }
  auto rows = db.prepare(
      fmt::format("select id, spec, status, {} from runs where study_id = ? order by id", column_list(run_columns())));
  rows.bind(s.study_id);
  while (rows.step()) {
    const std::int64_t id = rows.column_int64(0);
    RunSpec run;
    std::string identity;
    try {
      identity = run_identity(rows.column_text(1));
      run = run_spec_from_json(nlohmann::json::parse(rows.column_text(1)));
    } catch (const std::exception& error) {
      throw refuse(fmt::format("has run {} whose spec cannot be read ({})", id, error.what()));
    }
    if (!defined.contains(identity))
      throw refuse(fmt::format("has run {} ({}) that its study's definition does not have", id, describe_run(run)));
    RunState state{id, rows.column_text(2), std::nullopt};
    if (const auto found = checkpoints.find(id); found != checkpoints.end()) state.checkpoint_steps = found->second;
    if (!s.runs.emplace(identity, state).second) throw refuse(fmt::format("has run {} twice", id));
    s.order.push_back(identity);
  }
  if (s.runs.size() != defined.size())
    throw refuse(fmt::format("holds {} of the {} runs of study '{}': a shard registers them all", s.runs.size(),
                             defined.size(), s.name));
}

// Every value of a finished run that must be equal wherever it ran: its compared columns, its results and
// samples, each by its exact bytes.
std::string finished_run_bits(Database& db, std::int64_t run_id) {
  std::string bits;
  const auto add = [&](const std::string& sql) {
    auto rows = db.prepare(sql);
    rows.bind(run_id);
    while (rows.step()) {
      for (int c = 0; c < rows.column_count(); ++c) bits += rows.column_exact(c);
      bits += '\n';
    }
  };
  add(fmt::format("select {} from runs where id = ?", column_list(kComparedColumns)));
  add("select quantity, mean, stderr, n_eff, stddev from results where run_id = ? order by quantity");
  std::vector<std::string> columns;
  {
    auto names = db.prepare("select name from pragma_table_info('samples') where name != 'run_id' order by cid");
    while (names.step()) columns.push_back(names.column_text(0));
  }
  add(fmt::format("select {} from samples where run_id = ? order by sample_index", column_list(columns)));
  return bits;
}

std::string run_label(Database& db, std::int64_t run_id) {
  auto spec = db.prepare("select spec from runs where id = ?");
  spec.bind(run_id);
  if (!spec.step()) return fmt::format("run {}", run_id);
  try {
    return fmt::format("run {} ({})", run_id,
                       describe_run(run_spec_from_json(nlohmann::json::parse(spec.column_text(0)))));
  } catch (const std::exception&) {
    return fmt::format("run {}", run_id);
  }
}

std::vector<std::string> table_columns(Database& db, std::string_view table) {
  std::vector<std::string> columns;
  auto names = db.prepare("select name from pragma_table_info(?) order by cid");
  names.bind(table);
  while (names.step()) columns.push_back(names.column_text(0));
  return columns;
}

// Copies `select COLUMNS from TABLE where run_id = ?` of the shard into the target under the target's run id.
void copy_rows(Database& from, std::int64_t from_id, Database& to, std::int64_t to_id, std::string_view table,
               const std::vector<std::string>& columns) {
  auto select = from.prepare(fmt::format("select {} from {} where run_id = ?", column_list(columns), table));
  select.bind(from_id);
  std::string marks;
  for (std::size_t i = 0; i < columns.size(); ++i) marks += ", ?";
  auto insert = to.prepare(fmt::format("insert into {} (run_id, {}) values (?{})", table, column_list(columns), marks));
  while (select.step()) {
    insert.reset().bind(to_id);
    for (int c = 0; c < static_cast<int>(columns.size()); ++c) insert.bind_column(select, c);
    insert.run();
  }
}

// The target's id of a shard's build, inserted if the target does not have it.
std::int64_t target_build(Database& from, std::int64_t from_build, Database& to) {
  constexpr std::string_view kColumns = "version, source, compiler, march, build_type";
  auto select = from.prepare(fmt::format("select {} from builds where id = ?", kColumns));
  select.bind(from_build);
  if (!select.step()) from.fail(fmt::format("build {} of a run attempt is not in builds", from_build));
  auto insert =
      to.prepare(fmt::format("insert into builds ({}) values (?, ?, ?, ?, ?) on conflict do nothing", kColumns));
  for (int c = 0; c < 5; ++c) insert.bind_column(select, c);
  insert.run();
  auto find = to.prepare(
      "select id from builds where version = ? and source = ? and compiler = ? and march = ? and "
      "build_type = ?");
  for (int c = 0; c < 5; ++c) find.bind_column(select, c);
  if (!find.step()) to.fail("the build just inserted is not there");
  return find.column_int64(0);
}

// Replaces everything the target holds of one run by what the shard holds: the outcome columns of its runs row
// (a run a killed process left running becomes interrupted: no one runs it now), results, samples, checkpoint
// and attempts.
void take_run(Database& from, std::int64_t from_id, Database& to, std::int64_t to_id) {
  {
    auto select = from.prepare(fmt::format("select {} from runs where id = ?", column_list(kOutcomeColumns)));
    select.bind(from_id);
    if (!select.step()) from.fail(fmt::format("run {} vanished", from_id));
    std::string assignments;
    for (std::string_view column : kOutcomeColumns)
      assignments += fmt::format("{}{} = ?", assignments.empty() ? "" : ", ", column);
    auto update = to.prepare(fmt::format("update runs set {} where id = ?", assignments));
    for (int c = 0; c < static_cast<int>(kOutcomeColumns.size()); ++c) update.bind_column(select, c);
    update.bind(to_id).run();
    to.prepare("update runs set status = 'interrupted' where id = ? and status = 'running'").bind(to_id).run();
  }
  for (std::string_view table : {"results", "samples", "checkpoints", "run_attempts"})
    to.prepare(fmt::format("delete from {} where run_id = ?", table)).bind(to_id).run();
  copy_rows(from, from_id, to, to_id, "results", {"quantity", "mean", "stderr", "n_eff", "stddev"});
  std::vector<std::string> sample_columns = table_columns(to, "samples");
  std::erase(sample_columns, "run_id");
  copy_rows(from, from_id, to, to_id, "samples", sample_columns);
  copy_rows(from, from_id, to, to_id, "checkpoints", {"strain", "steps", "state", "updated"});
  auto attempts = from.prepare(
      "select attempt, build_id, host, started, ended from run_attempts where run_id = ? order by attempt");
  attempts.bind(from_id);
  auto insert = to.prepare(
      "insert into run_attempts (run_id, attempt, build_id, host, started, ended) values (?, ?, ?, ?, ?, ?)");
  while (attempts.step())
    insert.reset()
        .bind(to_id)
        .bind_column(attempts, 0)
        .bind(target_build(from, attempts.column_int64(1), to))
        .bind_column(attempts, 2)
        .bind_column(attempts, 3)
        .bind_column(attempts, 4)
        .run();
}

// The study in the target: found (and checked as register_study checks a study that grows) or registered from
// the first shard. Returns its id.
std::int64_t target_study(Database& to, const Shard& first) {
  auto find = to.prepare("select id, base, spec from studies where name = ?");
  find.bind(first.name);
  if (!find.step()) {
    auto select =
        first.db->prepare("select name, spec, base, code_version, created, updated from studies where id = ?");
    select.bind(first.study_id);
    select.step();
    auto insert =
        to.prepare("insert into studies (name, spec, base, code_version, created, updated) values (?, ?, ?, ?, ?, ?)");
    for (int c = 0; c < 6; ++c) insert.bind_column(select, c);
    insert.run();
    return to.last_insert_rowid();
  }
  const std::int64_t id = find.column_int64(0);
  if (const auto shard = shard_of_study(to, id))
    throw StoreError(fmt::format("--into '{}' holds shard {}/{} of study '{}' itself: merge into a database of its own",
                                 to.path(), shard->index, shard->count, first.name));
  if (comparable_base(find.column_text(1)) != comparable_base(first.base))
    throw StoreError(
        fmt::format("--into '{}' holds study '{}' with other base settings than the shards' (they differ "
                    "at {}): merge into another database",
                    to.path(), first.name,
                    differing_paths(comparable_base(find.column_text(1)).dump(), comparable_base(first.base).dump())));
  auto stored = to.prepare("select id, spec from runs where study_id = ? order by id");
  stored.bind(id);
  while (stored.step())
    if (!first.runs.contains(run_identity(stored.column_text(1))))
      throw StoreError(
          fmt::format("--into '{}' holds {} of study '{}' that the shards' definition does not have: "
                      "merge into another database",
                      to.path(), run_label(to, stored.column_int64(0)), first.name));
  if (find.column_text(2) != first.spec)
    to.prepare(std::string("update studies set spec = ?, base = ?, updated = ") + kSqlNow + " where id = ?")
        .bind(first.spec)
        .bind(first.base)
        .bind(id)
        .run();
  return id;
}

// The merge into an open target, in one transaction.
void merge_into(Database& to, const std::vector<Shard>& shards, MergeReport& report) {
  Transaction transaction(to);
  const Shard& first = shards.front();
  const std::int64_t study_id = target_study(to, first);
  std::map<std::string, RunState> kept;
  {
    auto rows = to.prepare(
        "select r.id, r.spec, r.status, c.steps from runs r left join checkpoints c on c.run_id = r.id "
        "where r.study_id = ?");
    rows.bind(study_id);
    while (rows.step())
      kept.emplace(run_identity(rows.column_text(1)),
                   RunState{rows.column_int64(0), rows.column_text(2),
                            rows.column_is_null(3) ? std::nullopt : std::optional(rows.column_int64(3))});
  }
  // A run new to the target is inserted with what identifies it (in the shards' run order, so that a new target
  // numbers the runs as one process does), pending until a shard's row is taken.
  std::vector<std::string> identifying = table_columns(to, "runs");
  std::erase_if(identifying, [](const std::string& column) {
    return column == "id" || column == "study_id" ||
           std::find(kOutcomeColumns.begin(), kOutcomeColumns.end(), column) != kOutcomeColumns.end();
  });
  std::string marks;
  for (std::size_t i = 0; i < identifying.size(); ++i) marks += ", ?";
  auto insert =
      to.prepare(fmt::format("insert into runs (study_id, {}) values (?{})", column_list(identifying), marks));
  auto select = first.db->prepare(fmt::format("select {} from runs where id = ?", column_list(identifying)));
  for (const std::string& identity : first.order) {
    auto target = kept.find(identity);
    if (target == kept.end()) {
      select.reset().bind(first.runs.at(identity).id);
      select.step();
      insert.reset().bind(study_id);
      for (int c = 0; c < static_cast<int>(identifying.size()); ++c) insert.bind_column(select, c);
      insert.run();
      target = kept.emplace(identity, RunState{to.last_insert_rowid(), std::string(run_status::pending), std::nullopt})
                   .first;
    }
    const RunState& in_target = target->second;
    const Shard* winner = nullptr;
    RunState best = in_target;
    for (const Shard& shard : shards) {
      const RunState& candidate = shard.runs.at(identity);
      if (is_finished(in_target.status) && is_finished(candidate.status) &&
          finished_run_bits(to, in_target.id) != finished_run_bits(*shard.db, candidate.id))
        throw StoreError(
            fmt::format("{} is finished in '{}' and in shard '{}' with results that are not bitwise "
                        "equal: refusing to merge (nothing written)",
                        run_label(to, in_target.id), to.path(), shard.path));
      if (supersedes(candidate, best)) {
        best = candidate;
        winner = &shard;
      }
    }
    if (winner) {
      take_run(*winner->db, best.id, to, in_target.id);
      ++report.taken;
    }
  }
  report.runs = static_cast<std::int64_t>(first.order.size());
  auto tally = to.prepare(
      "select sum(status in ('done', 'not_converged')), sum(status = 'failed'), "
      "sum(status not in ('done', 'not_converged', 'failed') and id in (select run_id from checkpoints)) "
      "from runs where study_id = ?");
  tally.bind(study_id);
  tally.step();
  report.finished = tally.column_int64(0);
  report.failed = tally.column_int64(1);
  report.checkpointed = tally.column_int64(2);
  transaction.commit();
}

// fsync(2) of a file or directory; a failure is the merge's (the rename must not outrun the data).
void sync_path(const std::string& path, bool directory) {
  const int fd = ::open(path.c_str(), (directory ? O_RDONLY | O_DIRECTORY : O_RDWR) | O_CLOEXEC);
  if (fd < 0 || ::fsync(fd) != 0) {
    const int error = errno;
    if (fd >= 0) ::close(fd);
    throw StoreError(fmt::format("cannot sync '{}' to disk: {}", path, std::strerror(error)));
  }
  ::close(fd);
}

void remove_database_files(const std::string& path) {
  for (const std::string& file : {path, path + "-wal", path + "-shm", path + "-journal"}) ::unlink(file.c_str());
}

}  // namespace

MergeReport merge_shards(const std::vector<std::string>& shard_paths, const std::string& target_path) {
  if (shard_paths.empty()) throw StoreError("merge: name at least one shard database");
  const WriterLock lock(target_path, "merge");  // checks the target's path first

  // One file given twice, by any name (./x, a hard link, a symbolic link), would count its shard twice.
  std::map<std::pair<dev_t, ino_t>, std::string> files;
  struct stat target_file {};
  const bool target_exists = ::stat(target_path.c_str(), &target_file) == 0;
  for (const std::string& path : shard_paths) {
    struct stat info {};
    if (::stat(path.c_str(), &info) != 0) continue;  // the open below says why
    if (target_exists && info.st_dev == target_file.st_dev && info.st_ino == target_file.st_ino)
      throw StoreError(fmt::format("shard '{}' is the --into database '{}' itself: merge into a database of its own",
                                   path, target_path));
    const auto [same, added] = files.try_emplace({info.st_dev, info.st_ino}, path);
    if (!added)
      throw StoreError(fmt::format("shard '{}' is given twice (it is the file '{}' names): give each shard database "
                                   "once",
                                   path, same->second));
  }

  std::vector<Shard> shards;
  for (const std::string& path : shard_paths) {
    Shard& s = shards.emplace_back();
    s.path = path;
    s.store = std::make_unique<ResultsStore>(path, StoreOptions{.read_only = true});
    s.db = s.store->db_.get();
    check_shard(s, results_schema_version());
  }
  const Shard& first = shards.front();
  MergeReport report;
  report.study = first.name;
  report.shards = {0, first.shard.count};
  for (const Shard& s : shards) {
    if (s.name != first.name)
      throw StoreError(
          fmt::format("shard '{}' holds study '{}', shard '{}' study '{}': merge the shards of one study "
                      "at a time",
                      s.path, s.name, first.path, first.name));
    if (s.spec != first.spec)
      throw StoreError(
          fmt::format("shard '{}' holds another definition of study '{}' than shard '{}' (the study files "
                      "differ at {}): merge only shards of one study file",
                      s.path, s.name, first.path, differing_paths(first.spec, s.spec)));
    if (s.shard.count != first.shard.count)
      throw StoreError(fmt::format("shard '{}' is shard {}/{}, shard '{}' shard {}/{}: merge only shards of one split",
                                   s.path, s.shard.index, s.shard.count, first.path, first.shard.index,
                                   first.shard.count));
    report.shards_read.push_back(s.shard.index);
  }
  for (int i = 1; i <= first.shard.count; ++i)
    if (std::find(report.shards_read.begin(), report.shards_read.end(), i) == report.shards_read.end())
      report.shards_missing.push_back(i);
  // A run finished in two shards must be one result.
  for (const std::string& identity : first.order) {
    const Shard* finished = nullptr;
    for (const Shard& s : shards) {
      const RunState& run = s.runs.at(identity);
      if (!is_finished(run.status)) continue;
      if (!finished) {
        finished = &s;
        continue;
      }
      if (finished_run_bits(*finished->db, finished->runs.at(identity).id) != finished_run_bits(*s.db, run.id))
        throw StoreError(
            fmt::format("{} is finished in shards '{}' and '{}' with results that are not bitwise equal: "
                        "refusing to merge (nothing written)",
                        run_label(*s.db, run.id), finished->path, s.path));
    }
  }

  // An existing target changes in one transaction; a new one is built beside it and renamed into place, so that
  // a merge killed at any point leaves the target as it was (absent) or complete.
  report.created = !file_exists(target_path);
  const std::string building = target_path + ".merging";  // only a merge into this target, under its lock, makes it
  remove_database_files(building);                         // what a killed merge left
  if (!report.created) {
    ResultsStore target(target_path);
    merge_into(*target.db_, shards, report);
    return report;
  }
  try {
    {
      ResultsStore target(building);
      merge_into(*target.db_, shards, report);
    }  // closed: SQLite checkpoints the WAL into the file and removes it
    sync_path(building, false);
    if (::rename(building.c_str(), target_path.c_str()) != 0)
      throw StoreError(fmt::format("cannot rename '{}' to '{}': {}", building, target_path, std::strerror(errno)));
    std::string directory = std::filesystem::path(target_path).parent_path().string();
    if (directory.empty()) directory = ".";
    sync_path(directory, true);
  } catch (...) {
    remove_database_files(building);
    throw;
  }
  return report;
}

}  // namespace shearstudy
