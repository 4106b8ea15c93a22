// The SQLite results store: the RAII layer over the C API, and the rows the engine writes and reads.
// The tables and views are defined in schemas/results.sql alone; this file reads that file at every open.
#include "engine/store.h"

#include <sqlite3.h>
#include <sys/resource.h>
#include <sys/statvfs.h>
#include <unistd.h>

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <sstream>
#include <utility>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "engine/parameters.h"

#ifndef SHEARSTUDY_SOURCE_DIR
#error "SHEARSTUDY_SOURCE_DIR must name the source tree (CMake defines it; by hand: -DSHEARSTUDY_SOURCE_DIR=\"/work/main\")"
#endif
#ifndef SHEARSTUDY_VERSION
#define SHEARSTUDY_VERSION "unknown"
#endif

namespace shearstudy {

namespace {

// The same expression as the schema's column defaults: UTC ISO 8601 with milliseconds.
constexpr const char* kNow = "strftime('%Y-%m-%dT%H:%M:%fZ', 'now')";

// The first line of a statement, for error messages that stay on one line.
std::string abbreviated(std::string_view sql) {
  const auto start = sql.find_first_not_of(" \t\n");
  if (start == std::string_view::npos) return {};
  sql.remove_prefix(start);
  std::string line(sql.substr(0, std::min(sql.find('\n'), std::size_t{80})));
  return line.size() < sql.size() ? line + " ..." : line;
}

// SQLite says only "disk I/O error", and its sqlite3_system_errno() is errno at the time it asks, not at the
// failure. What the user can fix is one of these, looked up after the fact; empty if none holds.
std::string io_failure_reason(const std::string& path) {
  for (const std::string& file : {path, path + "-wal", path + "-shm"}) {
    std::error_code error;
    if (std::filesystem::exists(file, error) && ::access(file.c_str(), W_OK) != 0)
      return fmt::format("'{}' cannot be written ({})", file, std::strerror(errno));
  }
  std::string directory = std::filesystem::path(path).parent_path().string();
  if (directory.empty()) directory = ".";
  if (::access(directory.c_str(), W_OK | X_OK) != 0)
    return fmt::format("its directory '{}' cannot be written ({})", directory, std::strerror(errno));
  struct statvfs disk {};
  if (::statvfs(directory.c_str(), &disk) == 0 && disk.f_bavail == 0)
    return fmt::format("the file system of '{}' is full", directory);
  // A file near the file size limit (ulimit -f): its next pages would cross it.
  struct rlimit limit {};
  if (::getrlimit(RLIMIT_FSIZE, &limit) == 0 && limit.rlim_cur != RLIM_INFINITY)
    for (const std::string& file : {path, path + "-wal"}) {
      std::error_code error;
      const auto size = std::filesystem::file_size(file, error);
      if (!error && size + 65536 > limit.rlim_cur)
        return fmt::format("'{}' has reached this process's file size limit of {} bytes (ulimit -f)", file,
                           limit.rlim_cur);
    }
  return {};
}

}  // namespace

// ---------------------------------------------------------------------------------------------------------
// Database

Database::Database(const std::string& path, std::chrono::milliseconds busy_timeout) : path_(path) {
  const int rc = sqlite3_open_v2(path.c_str(), &db_, SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE, nullptr);
  if (rc != SQLITE_OK) {
    const std::string message = db_ ? sqlite3_errmsg(db_) : sqlite3_errstr(rc);
    sqlite3_close_v2(db_);
    db_ = nullptr;
    throw StoreError(fmt::format("cannot open results store '{}': {}", path, message));
  }
  try {
    sqlite3_busy_timeout(db_, static_cast<int>(std::min<std::chrono::milliseconds::rep>(
                                  busy_timeout.count(), std::numeric_limits<int>::max())));
    // The first statement that reads the file: a file that is not a database fails here.
    auto journal = prepare("pragma journal_mode = wal");
    if (!journal.step()) fail("pragma journal_mode = wal returned nothing");
    const std::string mode = journal.column_text(0);
    if (mode != "wal" && mode != "memory")
      throw StoreError(fmt::format("results store '{}': cannot switch to WAL journal (got '{}'); readers would "
                                   "block the writer",
                                   path, mode));
    // NORMAL is durable against a crash of the process in WAL mode; only a power loss can lose the last commits.
    exec("pragma synchronous = normal");
    exec("pragma foreign_keys = on");
  } catch (...) {
    sqlite3_close_v2(db_);
    db_ = nullptr;
    throw;
  }
}

Database::~Database() {
  if (db_) sqlite3_close_v2(db_);
}

Database::Database(Database&& other) noexcept
    : path_(std::move(other.path_)), db_(std::exchange(other.db_, nullptr)) {}

Database& Database::operator=(Database&& other) noexcept {
  if (this != &other) {
    if (db_) sqlite3_close_v2(db_);
    path_ = std::move(other.path_);
    db_ = std::exchange(other.db_, nullptr);
  }
  return *this;
}

void Database::fail(std::string_view context) const {
  const int code = sqlite3_errcode(db_);
  std::string message = sqlite3_errmsg(db_);
  if (code == SQLITE_NOTADB) throw StoreError(fmt::format("'{}' is not an SQLite database ({})", path_, message));
  if (code == SQLITE_IOERR || code == SQLITE_FULL || code == SQLITE_CANTOPEN || code == SQLITE_READONLY) {
    if (const std::string reason = io_failure_reason(path_); !reason.empty()) message += ": " + reason;
  }
  throw StoreError(fmt::format("results store '{}': {} (in: {})", path_, message, context));
}

void Database::exec(const std::string& sql) {
  char* error = nullptr;
  if (sqlite3_exec(db_, sql.c_str(), nullptr, nullptr, &error) != SQLITE_OK) {
    sqlite3_free(error);  // the same text as sqlite3_errmsg(), which fail() reports
    fail(abbreviated(sql));
  }
}

Statement Database::prepare(std::string_view sql) { return Statement(*this, sql); }

std::int64_t Database::last_insert_rowid() const { return sqlite3_last_insert_rowid(db_); }

std::int64_t Database::changes() const { return sqlite3_changes64(db_); }

// ---------------------------------------------------------------------------------------------------------
// Statement

Statement::Statement(Database& db, std::string_view sql) : db_(&db) {
  if (sqlite3_prepare_v2(db.handle(), sql.data(), static_cast<int>(sql.size()), &stmt_, nullptr) != SQLITE_OK)
    db.fail(abbreviated(sql));
}

Statement::~Statement() {
  if (stmt_) sqlite3_finalize(stmt_);
}

Statement::Statement(Statement&& other) noexcept
    : db_(other.db_), stmt_(std::exchange(other.stmt_, nullptr)), bound_(other.bound_) {}

int Statement::next_index() { return ++bound_; }

Statement& Statement::bind_int64(std::int64_t value) {
  if (sqlite3_bind_int64(stmt_, next_index(), value) != SQLITE_OK) db_->fail(abbreviated(sqlite3_sql(stmt_)));
  return *this;
}

Statement& Statement::bind(double value) {
  const int index = next_index();
  const int rc = std::isnan(value) ? sqlite3_bind_null(stmt_, index) : sqlite3_bind_double(stmt_, index, value);
  if (rc != SQLITE_OK) db_->fail(abbreviated(sqlite3_sql(stmt_)));
  return *this;
}

Statement& Statement::bind(std::string_view text) {
  // A null data pointer would bind NULL rather than the empty string.
  const char* data = text.data() ? text.data() : "";
  if (sqlite3_bind_text64(stmt_, next_index(), data, text.size(), SQLITE_TRANSIENT, SQLITE_UTF8) != SQLITE_OK)
    db_->fail(abbreviated(sqlite3_sql(stmt_)));
  return *this;
}

Statement& Statement::bind(std::span<const std::byte> blob) {
  static constexpr std::byte empty{};
  const void* data = blob.empty() ? &empty : blob.data();  // a zero-length blob, not NULL
  if (sqlite3_bind_blob64(stmt_, next_index(), data, blob.size(), SQLITE_TRANSIENT) != SQLITE_OK)
    db_->fail(abbreviated(sqlite3_sql(stmt_)));
  return *this;
}

Statement& Statement::bind(std::nullptr_t) {
  if (sqlite3_bind_null(stmt_, next_index()) != SQLITE_OK) db_->fail(abbreviated(sqlite3_sql(stmt_)));
  return *this;
}

bool Statement::step() {
  const int rc = sqlite3_step(stmt_);
  if (rc == SQLITE_ROW) return true;
  if (rc == SQLITE_DONE) return false;
  db_->fail(abbreviated(sqlite3_sql(stmt_)));
}

void Statement::run() {
  while (step()) {
  }
}

Statement& Statement::reset() {
  sqlite3_reset(stmt_);  // its return code repeats the last step's error, already reported
  sqlite3_clear_bindings(stmt_);
  bound_ = 0;
  return *this;
}

int Statement::column_count() const { return sqlite3_column_count(stmt_); }

std::string Statement::column_name(int i) const { return sqlite3_column_name(stmt_, i); }

bool Statement::column_is_null(int i) const { return sqlite3_column_type(stmt_, i) == SQLITE_NULL; }

std::int64_t Statement::column_int64(int i) const { return sqlite3_column_int64(stmt_, i); }

double Statement::column_double(int i) const {
  return column_is_null(i) ? std::numeric_limits<double>::quiet_NaN() : sqlite3_column_double(stmt_, i);
}

std::string Statement::column_text(int i) const {
  const auto* text = reinterpret_cast<const char*>(sqlite3_column_text(stmt_, i));
  return text ? std::string(text, static_cast<std::size_t>(sqlite3_column_bytes(stmt_, i))) : std::string();
}

std::vector<std::byte> Statement::column_blob(int i) const {
  const auto* data = static_cast<const std::byte*>(sqlite3_column_blob(stmt_, i));
  const auto size = static_cast<std::size_t>(sqlite3_column_bytes(stmt_, i));
  return data ? std::vector<std::byte>(data, data + size) : std::vector<std::byte>();
}

// ---------------------------------------------------------------------------------------------------------
// Transaction

Transaction::Transaction(Database& db) : db_(db) { db_.exec("begin immediate"); }

Transaction::~Transaction() {
  // SQLite rolls back by itself after some errors (disk full, I/O); a second rollback would only fail.
  if (active_ && !sqlite3_get_autocommit(db_.handle())) sqlite3_exec(db_.handle(), "rollback", nullptr, nullptr, nullptr);
}

void Transaction::commit() {
  db_.exec("commit");
  active_ = false;
}

// ---------------------------------------------------------------------------------------------------------
// Helpers of the store

namespace {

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

// schemas/results.sql, compiled in by CMake (generated/results_schema.inc), so that the binary needs no source
// tree; editing the file reconfigures and rebuilds.
constexpr std::string_view kResultsSchema =
#include "results_schema.inc"
    ;
constexpr std::string_view kResultsSchemaName = "schemas/results.sql";

// The N of the schema's `pragma user_version = N` line (a statement, not a mention in a comment).
int schema_version_of(const std::string& schema) {
  std::istringstream lines(schema);
  std::string line;
  while (std::getline(lines, line)) {
    std::string lower;
    for (char ch : line)
      if (!std::isspace(static_cast<unsigned char>(ch))) lower += static_cast<char>(std::tolower(ch));
    constexpr std::string_view prefix = "pragmauser_version=";
    if (lower.starts_with(prefix)) return std::stoi(lower.substr(prefix.size()));
  }
  throw StoreError(fmt::format("the results schema {} has no 'pragma user_version = N' line", kResultsSchemaName));
}

// An existing file that is not a results store is refused before the read-write open, which would switch it
// to WAL mode and so change someone else's file. Read-only here; apply_schema() checks again under the lock.
void refuse_foreign_file(const std::string& path) {
  std::error_code error;
  if (!std::filesystem::is_regular_file(path, error) || std::filesystem::file_size(path, error) == 0) return;
  sqlite3* db = nullptr;
  std::string problem;
  if (sqlite3_open_v2(path.c_str(), &db, SQLITE_OPEN_READONLY, nullptr) == SQLITE_OK) {
    sqlite3_stmt* statement = nullptr;
    const char* sql =
        "select (select count(*) from sqlite_master where name not like 'sqlite_%'), "
        "(select user_version from pragma_user_version)";
    if (sqlite3_prepare_v2(db, sql, -1, &statement, nullptr) == SQLITE_OK && sqlite3_step(statement) == SQLITE_ROW) {
      if (sqlite3_column_int64(statement, 0) > 0 && sqlite3_column_int64(statement, 1) == 0)
        problem = fmt::format("'{}' is an SQLite database but not a shearstudy results store (it has tables and no "
                              "schema version): use another file",
                              path);
    } else if (sqlite3_errcode(db) == SQLITE_NOTADB) {
      problem = fmt::format("'{}' is not an SQLite database ({})", path, sqlite3_errmsg(db));
    }
    sqlite3_finalize(statement);
  }
  sqlite3_close_v2(db);
  if (!problem.empty()) throw StoreError(problem);
}

// Fails early, with a message that says what to fix, where SQLite would only say "unable to open".
const std::string& checked_location(const std::string& path) {
  namespace fs = std::filesystem;
  // SQLite would take both for a private database that vanishes at exit, with every result in it.
  if (path.empty()) throw StoreError("the results store path is empty: name a database file");
  if (path == ":memory:")
    throw StoreError("results store ':memory:' would vanish when the program ends: name a database file");
  const fs::path file(path);
  fs::path directory = file.parent_path();
  if (directory.empty()) directory = ".";
  std::error_code error;
  if (fs::is_directory(file, error)) throw StoreError(fmt::format("results store '{}' is a directory", path));
  if (!fs::is_directory(directory, error))
    throw StoreError(fmt::format("cannot create results store '{}': directory '{}' does not exist", path,
                                 directory.string()));
  if (::access(directory.c_str(), W_OK | X_OK) != 0)
    throw StoreError(fmt::format("cannot open results store '{}': directory '{}' is not writable (SQLite's WAL "
                                 "mode creates '{}-wal' and '{}-shm' beside the database)",
                                 path, directory.string(), file.filename().string(), file.filename().string()));
  if (fs::exists(file, error) && ::access(file.c_str(), R_OK | W_OK) != 0)
    throw StoreError(fmt::format("cannot open results store '{}': the file is not writable", path));
  refuse_foreign_file(path);
  return path;
}

std::string canonical_in(const std::string& store_path, std::string_view what, const std::string& text) {
  try {
    return canonical_json(text);
  } catch (const StoreError& error) {
    throw StoreError(fmt::format("results store '{}': {} {}", store_path, what, error.what()));
  }
}

// The JSON pointers at which two documents differ, for a message that says what changed.
std::string differing_paths(const std::string& before, const std::string& after) {
  const auto patch = nlohmann::json::diff(nlohmann::json::parse(before), nlohmann::json::parse(after));
  std::vector<std::string> paths;
  for (const auto& operation : patch) {
    auto path = operation.at("path").get<std::string>();
    if (path.empty()) path = "/";
    if (std::find(paths.begin(), paths.end(), path) == paths.end()) paths.push_back(path);
  }
  constexpr std::size_t kShown = 5;
  std::string text;
  for (std::size_t i = 0; i < std::min(paths.size(), kShown); ++i) text += (i ? ", " : "") + paths[i];
  if (paths.size() > kShown) text += fmt::format(" and {} more", paths.size() - kShown);
  return text;
}

// The rows the code adds to the schema: one per measured quantity, in kQuantities order.
void fill_quantities(Database& db) {
  auto quantity = db.prepare(
      "insert into quantities (name, position, description) values (?, ?, ?) "
      "on conflict (name) do update set position = excluded.position, description = excluded.description");
  for (std::size_t i = 0; i < kQuantityCount; ++i)
    quantity.reset().bind(kQuantities[i].name).bind(i).bind(kQuantities[i].description).run();
}

void fill_parameters(Database& db) {
  db.exec("delete from parameters");
  auto row = db.prepare(
      "insert into parameters (name, key, position, kind, role, default_value, units, meaning) "
      "values (?, ?, ?, ?, ?, ?, ?, ?)");
  const RunSpec defaults;
  int position = 0;
  for (const RunParameter& p : run_parameters()) {
    const std::vector<std::string> columns = parameter_columns(p);
    for (std::size_t side = 0; side < columns.size(); ++side)
      row.reset()
          .bind(columns[side])
          .bind(p.key)
          .bind(position++)
          .bind(kind_name(p.kind))
          .bind(role_name(p.role))
          .bind(parameter_value(defaults, p, side))
          .bind(p.units)
          .bind(p.meaning)
          .run();
  }
}

// What applying the schema fixes in a database: its version, the SQL of every table, index and view, and the
// rows of `tables` (exact: quote() prints reals to the last bit), one text per line.
std::string schema_state(Database& db, const std::vector<std::string>& tables) {
  std::string state;
  auto version = db.prepare("pragma user_version");
  version.step();
  state += fmt::format("user_version {}\n", version.column_int64(0));
  auto objects = db.prepare(
      "select type || ' ' || name || ' ' || tbl_name || ' ' || coalesce(sql, '') from sqlite_master "
      "where name not like 'sqlite_%' order by type, name");
  while (objects.step()) state += objects.column_text(0) + "\n";
  for (const std::string& table : tables) {
    std::string row_text;
    auto columns = db.prepare("select name from pragma_table_info(?)");
    columns.bind(table);
    while (columns.step())
      row_text += fmt::format("{}quote(\"{}\")", row_text.empty() ? "" : " || '|' || ", columns.column_text(0));
    if (row_text.empty()) return state + "missing table " + table + "\n";
    std::vector<std::string> rows;
    auto select = db.prepare(fmt::format("select {} from \"{}\"", row_text, table));
    while (select.step()) rows.push_back(select.column_text(0));
    std::sort(rows.begin(), rows.end());
    for (const std::string& row : rows) state += table + " " + row + "\n";
  }
  return state;
}

// True if `db` is what applying `schema` (and fill_quantities) would leave: compared with a store just made
// from the schema in memory, over the schema's objects and the rows of the tables the schema fills. A store
// migrated by `alter table` has other table SQL and is simply applied to again.
bool schema_is_applied(Database& db, const std::string& schema, int file_version) {
  {
    auto version = db.prepare("pragma user_version");
    version.step();
    if (version.column_int64(0) != file_version) return false;
  }
  Database fresh(":memory:", std::chrono::milliseconds(0));
  fresh.exec(schema);
  fill_quantities(fresh);
  fill_parameters(fresh);
  std::vector<std::string> filled;
  auto tables = fresh.prepare("select name from sqlite_master where type = 'table' and name not like 'sqlite_%'");
  while (tables.step()) {
    const std::string table = tables.column_text(0);
    auto rows = fresh.prepare(fmt::format("select exists (select 1 from \"{}\")", table));
    rows.step();
    if (rows.column_int64(0)) filled.push_back(table);
  }
  return schema_state(db, filled) == schema_state(fresh, filled);
}

bool table_exists(Database& db, std::string_view name) {
  auto found = db.prepare("select count(*) from sqlite_master where type = 'table' and name = ?");
  found.bind(name);
  found.step();
  return found.column_int64(0) > 0;
}

bool is_finished(std::string_view status) { return status == run_status::done || status == run_status::not_converged; }

}  // namespace

std::string results_schema_path() { return SHEARSTUDY_SOURCE_DIR "/schemas/results.sql"; }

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

// ---------------------------------------------------------------------------------------------------------
// ResultsStore

ResultsStore::ResultsStore(const std::string& path, StoreOptions options)
    : db_(checked_location(path), options.busy_timeout) {
  apply_schema();
}

void ResultsStore::apply_schema() {
  const std::string schema(kResultsSchema);
  const int file_version = schema_version_of(schema);

  // Opening a store that is up to date writes nothing: `status` and `analyze` then never wait for a study's
  // write lock, and a refused `run` (a changed base, another writer) leaves the file exactly as it was.
  if (schema_is_applied(db_, schema, file_version)) return;

  // Inside the write lock, so that two processes creating the same store do not both see it empty.
  Transaction transaction(db_);
  const std::int64_t db_version = [&] {
    auto version = db_.prepare("pragma user_version");  // finalized at once: a pending read blocks a drop
    version.step();
    return version.column_int64(0);
  }();
  if (db_version > file_version)
    throw StoreError(fmt::format("results store '{}' has schema version {}, newer than version {} of {}: use the "
                                 "shearstudy that wrote it, or another database",
                                 path(), db_version, file_version, kResultsSchemaName));
  if (db_version == 0) {
    auto objects = db_.prepare("select count(*) from sqlite_master where name not like 'sqlite_%'");
    objects.step();
    if (objects.column_int64(0) > 0)
      throw StoreError(fmt::format("'{}' is an SQLite database but not a shearstudy results store (it has tables "
                                   "and no schema version): use another file",
                                   path()));
  } else if (db_version < file_version) {
    // Migrations, one per version bump; the schema below then brings views and user_version up to date.
    // 1 -> 2: the quantity contact_time_number (a column of samples; results rows need nothing).
    if (db_version < 2) db_.exec("alter table samples add column contact_time_number real");
    // 2 -> 3: the analyses kind 'accuracy' in a CHECK constraint, which SQLite cannot alter: the table is
    // renamed here, made anew by the schema below, refilled and dropped.
    if (db_version < 3 && table_exists(db_, "analyses")) db_.exec("alter table analyses rename to analyses_before_v3");
    // 3 -> 4: the column checkpoint_interval takes its parameter's key; the table `parameters` is new.
    if (db_version < 4) {
      auto old_column = db_.prepare("select count(*) from pragma_table_info('runs') where name = 'checkpoint_interval'");
      old_column.step();
      if (old_column.column_int64(0) > 0)
        db_.exec("alter table runs rename column checkpoint_interval to checkpoint_interval_s");
    }
    if (file_version > 4)
      throw StoreError(fmt::format("results store '{}' has schema version {}, older than {}, and no migration "
                                   "exists",
                                   path(), db_version, file_version));
  }
  db_.exec(schema);
  if (table_exists(db_, "analyses_before_v3")) {
    std::string columns;
    {
      auto names = db_.prepare("select name from pragma_table_info('analyses_before_v3')");
      while (names.step()) columns += (columns.empty() ? "\"" : ", \"") + names.column_text(0) + "\"";
    }  // finalized: a pending statement would lock the table against the drop
    db_.exec(fmt::format("insert into analyses ({0}) select {0} from analyses_before_v3; drop table analyses_before_v3;",
                         columns));
    db_.exec(schema);  // the index went with the renamed table
  }
  fill_quantities(db_);
  fill_parameters(db_);
  transaction.commit();
}

std::int64_t ResultsStore::register_study(const std::string& name, const std::string& spec_json,
                                          const std::string& base_json) {
  std::lock_guard lock(mutex_);
  const std::string spec = canonical_in(path(), "study spec", spec_json);
  const std::string base = canonical_in(path(), "study base settings", base_json);
  Transaction transaction(db_);
  auto find = db_.prepare("select id, base from studies where name = ?");
  find.bind(name);
  std::int64_t id = 0;
  if (find.step()) {
    id = find.column_int64(0);
    const std::string stored_base = find.column_text(1);
    // Compared as JSON values, so that 10000 and 1e4 are the same setting.
    if (nlohmann::json::parse(stored_base) != nlohmann::json::parse(base))
      throw StoreError(fmt::format("results store '{}': study '{}' exists with other base settings (they differ at "
                                   "{}); to run these settings, give the study a new name or use a new results "
                                   "database",
                                   path(), name, differing_paths(stored_base, base)));
    db_.prepare(std::string("update studies set spec = ?, updated = ") + kNow + " where id = ?")
        .bind(spec)
        .bind(id)
        .run();
  } else {
    db_.prepare("insert into studies (name, spec, base, code_version) values (?, ?, ?, ?)")
        .bind(name)
        .bind(spec)
        .bind(base)
        .bind(SHEARSTUDY_VERSION)
        .run();
    id = db_.last_insert_rowid();
  }
  transaction.commit();
  return id;
}

std::optional<std::int64_t> ResultsStore::find_study(const std::string& name) {
  std::lock_guard lock(mutex_);
  auto find = db_.prepare("select id from studies where name = ?");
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
  Transaction transaction(db_);
  auto insert = db_.prepare(fmt::format(
      "insert into runs (study_id, spec, {}) values ({}) on conflict (study_id, spec) do nothing",
      joined(run_columns()), placeholders(static_cast<int>(run_columns().size()) + 2)));
  auto find = db_.prepare("select id, status from runs where study_id = ? and spec = ?");
  std::vector<RunRow> rows;
  rows.reserve(run_spec_jsons.size());
  for (std::size_t i = 0; i < run_spec_jsons.size(); ++i) {
    const std::string spec = canonical_in(path(), "run spec", run_spec_jsons[i]);
    insert.reset().bind(study_id).bind(spec);
    bind_columns(insert, runs[i]);
    insert.run();
    find.reset().bind(study_id).bind(spec);
    if (!find.step()) db_.fail("the run just inserted is not there");
    rows.push_back({find.column_int64(0), find.column_text(1), spec});
  }
  transaction.commit();
  return rows;
}

std::vector<ResultsStore::RunRow> ResultsStore::runs_of_study(std::int64_t study_id) {
  std::lock_guard lock(mutex_);
  auto select = db_.prepare("select id, status, spec from runs where study_id = ? order by id");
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

}  // namespace

void ResultsStore::mark_running(std::int64_t run_id) {
  std::lock_guard lock(mutex_);
  Transaction transaction(db_);
  db_.prepare(std::string("update runs set status = 'running', error = null, started = coalesce(started, ") + kNow +
              ") where id = ? and status not in ('done', 'not_converged')")
      .bind(run_id)
      .run();
  if (db_.changes() == 0) explain_unchanged_run(db_, run_id, "start");
  transaction.commit();
}

void ResultsStore::mark_interrupted(std::int64_t run_id) {
  std::lock_guard lock(mutex_);
  db_.prepare("update runs set status = 'interrupted' where id = ? and status = 'running'").bind(run_id).run();
}

std::int64_t ResultsStore::recover_stale_runs(std::int64_t study_id) {
  std::lock_guard lock(mutex_);
  db_.prepare("update runs set status = 'interrupted' where study_id = ? and status = 'running'")
      .bind(study_id)
      .run();
  return db_.changes();
}

void ResultsStore::save_checkpoint(std::int64_t run_id, double strain, std::int64_t steps,
                                   std::span<const std::byte> state) {
  std::lock_guard lock(mutex_);
  Transaction transaction(db_);
  db_.prepare(std::string("insert into checkpoints (run_id, strain, steps, state, updated) values (?, ?, ?, ?, ") +
              kNow +
              ") on conflict (run_id) do update set strain = excluded.strain, steps = excluded.steps, "
              "state = excluded.state, updated = excluded.updated")
      .bind(run_id)
      .bind(strain)
      .bind(steps)
      .bind(state)
      .run();
  db_.prepare("update runs set total_strain = ?, steps = ? where id = ?").bind(strain).bind(steps).bind(run_id).run();
  transaction.commit();
}

std::optional<Checkpoint> ResultsStore::load_checkpoint(std::int64_t run_id) {
  std::lock_guard lock(mutex_);
  auto select = db_.prepare("select strain, steps, state, updated from checkpoints where run_id = ?");
  select.bind(run_id);
  if (!select.step()) return std::nullopt;
  return Checkpoint{select.column_double(0), select.column_int64(1), select.column_blob(2), select.column_text(3)};
}

void ResultsStore::delete_checkpoint(std::int64_t run_id) {
  std::lock_guard lock(mutex_);
  db_.prepare("delete from checkpoints where run_id = ?").bind(run_id).run();
}

void ResultsStore::store_finished_run(const FinishedRun& run) {
  if (!is_finished(run.status))
    throw StoreError(fmt::format("results store '{}': run {} cannot be stored as finished with status '{}'", path(),
                                 run.run_id, run.status));
  const std::vector<Sample> thinned = run.samples.size() > kMaxSamplesPerRun
                                          ? downsample(run.samples, kMaxSamplesPerRun)
                                          : std::vector<Sample>();
  const std::vector<Sample>& samples = run.samples.size() > kMaxSamplesPerRun ? thinned : run.samples;

  std::lock_guard lock(mutex_);
  Transaction transaction(db_);
  db_.prepare(std::string("update runs set status = ?, error = null, steady_state_start_strain = ?, "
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
  if (db_.changes() == 0) explain_unchanged_run(db_, run.run_id, "finish");

  db_.prepare("delete from results where run_id = ?").bind(run.run_id).run();
  auto result = db_.prepare("insert into results (run_id, quantity, mean, stderr, n_eff, stddev) values (?, ?, ?, ?, ?, ?)");
  for (std::size_t i = 0; i < kQuantityCount; ++i) {
    const QuantityResult& q = run.quantities[i];
    result.reset().bind(run.run_id).bind(kQuantities[i].name).bind(q.mean).bind(q.standard_error).bind(q.n_eff);
    result.bind(q.stddev).run();
  }

  db_.prepare("delete from samples where run_id = ?").bind(run.run_id).run();
  std::string columns = "run_id, sample_index, strain";
  for (const auto& info : kQuantities) columns += fmt::format(", {}", info.name);
  auto sample = db_.prepare(
      fmt::format("insert into samples ({}) values ({})", columns, placeholders(3 + static_cast<int>(kQuantityCount))));
  for (std::size_t i = 0; i < samples.size(); ++i) {
    sample.reset().bind(run.run_id).bind(i).bind(samples[i].strain);
    for (double value : samples[i].values) sample.bind(value);
    sample.run();
  }

  db_.prepare("delete from checkpoints where run_id = ?").bind(run.run_id).run();
  transaction.commit();
}

void ResultsStore::store_failed_run(std::int64_t run_id, const std::string& reason, std::int64_t steps,
                                    double strain) {
  std::lock_guard lock(mutex_);
  Transaction transaction(db_);
  db_.prepare(std::string("update runs set status = 'failed', error = ?, steps = ?, total_strain = ?, finished = ") +
              kNow + " where id = ? and status not in ('done', 'not_converged')")
      .bind(reason)
      .bind(steps)
      .bind(strain)
      .bind(run_id)
      .run();
  if (db_.changes() == 0) explain_unchanged_run(db_, run_id, "fail");
  transaction.commit();
}

std::vector<StudyStatus> ResultsStore::study_status() {
  std::lock_guard lock(mutex_);
  std::vector<StudyStatus> studies;
  auto study = db_.prepare("select id, name, created, code_version from studies order by id");
  while (study.step())
    studies.push_back({study.column_int64(0), study.column_text(1), study.column_text(2), study.column_text(3), {}, {}});

  auto counts = db_.prepare("select status, count(*) from runs where study_id = ? group by status");
  auto failures =
      db_.prepare("select id, spec, coalesce(error, '') from runs where study_id = ? and status = 'failed' order by id");
  for (StudyStatus& s : studies) {
    counts.reset().bind(s.id);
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
    while (failures.step()) s.failures.push_back({failures.column_int64(0), failures.column_text(1), failures.column_text(2)});
  }
  return studies;
}

}  // namespace shearstudy
