// The SQLite results store: the RAII layer over the C API, and the rows the engine writes and reads.
// The tables and views are defined in schemas/results.sql alone; this file reads that file at every open.
#include "engine/store/store.h"

#include <sqlite3.h>
#include <sys/resource.h>
#include <sys/stat.h>
#include <sys/statvfs.h>
#include <unistd.h>

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <map>
#include <set>
#include <sstream>
#include <utility>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "engine/study/parameters.h"
#include "engine/study/study.h"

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

namespace {

bool file_exists(const std::string& path) {
  struct stat info {};
  return ::lstat(path.c_str(), &info) == 0;
}

// "file:" + the absolute path with every byte outside [A-Za-z0-9/._-] percent-escaped + "?immutable=1": the
// one URI the store builds, for a file that is read but cannot be written (OpenMode::read_only).
std::string immutable_uri(const std::string& path) {
  std::string absolute = std::filesystem::absolute(path).string();
  std::string uri = "file:";
  for (unsigned char ch : absolute) {
    if (std::isalnum(ch) || ch == '/' || ch == '.' || ch == '_' || ch == '-') uri += static_cast<char>(ch);
    else uri += fmt::format("%{:02X}", ch);
  }
  return uri + "?immutable=1";
}

// Whether this process could write the file and make files beside it.
bool writable_here(const std::string& path) {
  std::string directory = std::filesystem::path(path).parent_path().string();
  if (directory.empty()) directory = ".";
  return ::access(path.c_str(), W_OK) == 0 && ::access(directory.c_str(), W_OK | X_OK) == 0;
}

}  // namespace

Database::Database(const std::string& path, std::chrono::milliseconds busy_timeout, OpenMode mode)
    : path_(path), mode_(mode) {
  int rc = SQLITE_OK;
  if (mode == OpenMode::read_only) {
    had_wal_ = file_exists(path + "-wal");
    had_shm_ = file_exists(path + "-shm");
    // No -wal: no writer is at work and the file holds every commit. If SQLite could not make (or remove) the
    // -wal and -shm a reader of a WAL database needs, the file is read as immutable instead.
    if (!had_wal_ && !writable_here(path))
      rc = sqlite3_open_v2(immutable_uri(path).c_str(), &db_, SQLITE_OPEN_READONLY | SQLITE_OPEN_URI, nullptr);
    else
      rc = sqlite3_open_v2(path.c_str(), &db_, SQLITE_OPEN_READONLY, nullptr);
  } else {
    rc = sqlite3_open_v2(path.c_str(), &db_, SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE, nullptr);
  }
  if (rc != SQLITE_OK) {
    const std::string message = db_ ? sqlite3_errmsg(db_) : sqlite3_errstr(rc);
    close();
    throw StoreError(fmt::format("cannot open results store '{}': {}", path, message));
  }
  try {
    sqlite3_busy_timeout(db_, static_cast<int>(std::min<std::chrono::milliseconds::rep>(
                                  busy_timeout.count(), std::numeric_limits<int>::max())));
    // The first statement that reads the file: a file that is not a database fails here.
    auto pages = prepare("pragma page_count");
    if (!pages.step()) fail("pragma page_count returned nothing");
    const bool empty = pages.column_int64(0) == 0;
    pages.reset();
    if (mode == OpenMode::read_write) {
      if (!empty) use_wal();
      // NORMAL is durable against a crash of the process in WAL mode; only a power loss can lose the last commits.
      exec("pragma synchronous = normal");
    }
    exec("pragma foreign_keys = on");
  } catch (...) {
    close();
    throw;
  }
}

void Database::use_wal() {
  auto journal = prepare("pragma journal_mode = wal");
  if (!journal.step()) fail("pragma journal_mode = wal returned nothing");
  const std::string mode = journal.column_text(0);
  if (mode != "wal" && mode != "memory")
    throw StoreError(fmt::format("results store '{}': cannot switch to WAL journal (got '{}'); readers would "
                                 "block the writer",
                                 path_, mode));
}

void Database::close() {
  if (!db_) return;
  sqlite3_close_v2(db_);
  db_ = nullptr;
  // A -wal that was there before is someone's (a writer at work, or one that died): left alone, and with it
  // a -shm this reader may have added.
  if (mode_ != OpenMode::read_only || had_wal_) return;
  if (!file_exists(path_ + "-wal") && (had_shm_ || !file_exists(path_ + "-shm"))) return;
  // This reader made the -wal and -shm files and cannot remove them (a reader cannot checkpoint). The last
  // connection that can write removes them as it closes, and SQLite's locks tell it whether it is the last:
  // if a writer has started meanwhile, it keeps them.
  sqlite3* tidy = nullptr;
  if (sqlite3_open_v2(path_.c_str(), &tidy, SQLITE_OPEN_READWRITE, nullptr) == SQLITE_OK &&
      sqlite3_db_readonly(tidy, "main") == 0)
    sqlite3_exec(tidy, "select count(*) from sqlite_master", nullptr, nullptr, nullptr);
  sqlite3_close_v2(tidy);
}

Database::~Database() { close(); }

Database::Database(Database&& other) noexcept
    : path_(std::move(other.path_)),
      db_(std::exchange(other.db_, nullptr)),
      mode_(other.mode_),
      had_wal_(other.had_wal_),
      had_shm_(other.had_shm_) {}

Database& Database::operator=(Database&& other) noexcept {
  if (this != &other) {
    close();
    path_ = std::move(other.path_);
    db_ = std::exchange(other.db_, nullptr);
    mode_ = other.mode_;
    had_wal_ = other.had_wal_;
    had_shm_ = other.had_shm_;
  }
  return *this;
}

void Database::fail(std::string_view context) const {
  const int code = sqlite3_errcode(db_);
  std::string message = sqlite3_errmsg(db_);
  if (code == SQLITE_NOTADB) throw StoreError(fmt::format("'{}' is not an SQLite database ({})", path_, message));
  if (code == SQLITE_CORRUPT)
    throw StoreError(fmt::format("results store '{}' is damaged ({}, in: {}): nothing in it is trusted; restore "
                                 "it from a copy (sqlite3's .recover may save what is left)",
                                 path_, message, context));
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

// The N of the schema's `pragma NAME = N` line (a statement, not a mention in a comment).
std::int64_t schema_pragma(std::string_view schema, std::string_view name) {
  std::istringstream lines{std::string(schema)};
  std::string line;
  const std::string prefix = fmt::format("pragma{}=", name);
  while (std::getline(lines, line)) {
    std::string lower;
    for (char ch : line)
      if (!std::isspace(static_cast<unsigned char>(ch))) lower += static_cast<char>(std::tolower(ch));
    if (lower.starts_with(prefix)) return std::stoll(lower.substr(prefix.size()));
  }
  throw StoreError(fmt::format("the results schema {} has no 'pragma {} = N' line", kResultsSchemaName, name));
}

int schema_version_of(const std::string& schema) { return static_cast<int>(schema_pragma(schema, "user_version")); }

// The application_id every results store carries (pragma application_id of schemas/results.sql).
std::int64_t our_application_id() {
  static const std::int64_t id = schema_pragma(kResultsSchema, "application_id");
  return id;
}

// The first schema version with application_id. It changed no table, so a store of the version before reads
// as one of this version; older stores carry application_id 0 and are told apart from other files by their
// tables.
constexpr int kApplicationIdVersion = 4;
constexpr std::array<std::string_view, 5> kLegacyTables = {"studies", "quantities", "runs", "results", "samples"};

std::int64_t pragma_value(Database& db, std::string_view name) {
  auto value = db.prepare(fmt::format("pragma {}", name));  // finalized at once: a pending read blocks a drop
  if (!value.step()) db.fail(fmt::format("pragma {} returned nothing", name));
  return value.column_int64(0);
}

bool table_exists(Database& db, std::string_view name) {
  auto found = db.prepare("select count(*) from sqlite_master where type = 'table' and name = ?");
  found.bind(name);
  found.step();
  return found.column_int64(0) > 0;
}

// What a database file is to the store, judged before anything is written to it.
struct StoreIdentity {
  enum class Kind { empty, ours, legacy, foreign } kind = Kind::foreign;
  std::int64_t version = 0;  // user_version
  std::string problem;       // for foreign: why, as the refusal says it
};

// `was_empty`: the file had no page when this connection looked before its write transaction, which makes
// page 1 (of an empty database) in its cache.
StoreIdentity identify(Database& db, bool was_empty = false) {
  StoreIdentity identity;
  const std::int64_t application_id = pragma_value(db, "application_id");
  identity.version = pragma_value(db, "user_version");
  std::int64_t objects = 0;
  {
    auto count = db.prepare("select count(*) from sqlite_master where name not like 'sqlite_%'");
    count.step();
    objects = count.column_int64(0);
  }
  if (pragma_value(db, "page_count") == 0 || (was_empty && application_id == 0 && identity.version == 0 && objects == 0)) {
    identity.kind = StoreIdentity::Kind::empty;
    return identity;
  }
  const auto refuse = [&](std::string why) {
    identity.kind = StoreIdentity::Kind::foreign;
    identity.problem = fmt::format("'{}' is an SQLite database but not a shearstudy results store ({}): use another "
                                   "file",
                                   db.path(), why);
    return identity;
  };
  const bool our_tables = std::all_of(kLegacyTables.begin(), kLegacyTables.end(),
                                      [&](std::string_view table) { return table_exists(db, table); });
  if (application_id == our_application_id()) {
    if (!our_tables) return refuse("it carries a results store's application_id but not its tables");
    identity.kind = StoreIdentity::Kind::ours;
    return identity;
  }
  if (application_id != 0)
    return refuse(fmt::format("its application_id is {:#x}, a results store's is {:#x}", application_id,
                              our_application_id()));
  if (objects == 0)
    return refuse(identity.version == 0 ? "it has no tables and no schema version" : "it has no tables");
  if (!our_tables) return refuse(identity.version == 0 ? "it has tables and no schema version" : "its tables are not a results store's");
  if (identity.version < 1 || identity.version >= kApplicationIdVersion)
    return refuse(fmt::format("it has the tables of one, schema version {} and no application_id", identity.version));
  identity.kind = StoreIdentity::Kind::legacy;
  return identity;
}

// pragma quick_check: the b-tree pages, their cells and records (not the indexes' agreement with the tables,
// which integrity_check adds at many times the cost). A damaged store is refused, not read.
void check_not_damaged(Database& db) {
  auto check = db.prepare("pragma quick_check(1)");
  if (!check.step()) db.fail("pragma quick_check returned nothing");
  std::string verdict = check.column_text(0);
  // SQLite's report spans lines ("*** in database main ***\nOn tree page ..."): one line here.
  std::replace(verdict.begin(), verdict.end(), '\n', ' ');
  if (const auto header = verdict.find("*** in database main *** "); header == 0) verdict.erase(0, 25);
  if (verdict != "ok")
    throw StoreError(fmt::format("results store '{}' is damaged (pragma quick_check: {}): nothing in it is trusted; "
                                 "restore it from a copy (sqlite3's .recover may save what is left)",
                                 db.path(), verdict.substr(0, 160)));
}

// Names SQLite reads as something else than a file of that name.
void check_store_name(const std::string& path) {
  if (path.empty()) throw StoreError("the results store path is empty: name a database file");
  // SQLite would take it for a private database that vanishes at exit, with every result in it.
  if (path == ":memory:")
    throw StoreError("results store ':memory:' would vanish when the program ends: name a database file");
  // A name that prints on more than one line (or moves the cursor) would garble every message naming it.
  if (const auto control = std::find_if(path.begin(), path.end(),
                                        [](unsigned char ch) { return std::iscntrl(ch) != 0; });
      control != path.end())
    throw StoreError(fmt::format("the results store name has a control character (byte {:#04x} at position {}): "
                                 "name a database file whose name prints on one line",
                                 static_cast<unsigned char>(*control), control - path.begin()));
  // With URI names enabled in the SQLite build, "file:x?mode=memory" would be a memory database too.
  std::string head = path.substr(0, 5);
  for (char& ch : head) ch = static_cast<char>(std::tolower(static_cast<unsigned char>(ch)));
  if (head == "file:")
    throw StoreError(fmt::format("results store '{}': a name starting with 'file:' is an SQLite URI, not a file; "
                                 "name the file as './{}' if that is its name",
                                 path, path));
}

// Why stat(2) failed on a path, in words a user acts on.
std::string stat_failure(const std::string& path, int error) {
  switch (error) {
    case ENOENT: {
      struct stat link {};
      if (::lstat(path.c_str(), &link) == 0 && S_ISLNK(link.st_mode))
        return "it is a symbolic link to a file that does not exist";
      return "no such file";
    }
    case ELOOP: return "its symbolic links form a loop (or are nested too deep)";
    case EACCES: return "permission denied (a directory on its path cannot be searched)";
    case ENOTDIR: return "a component of the path is not a directory";
    case ENAMETOOLONG: return "the name is too long";
    default: return std::strerror(error);
  }
}

std::string file_type_name(mode_t mode) {
  if (S_ISDIR(mode)) return "a directory";
  if (S_ISFIFO(mode)) return "a FIFO";
  if (S_ISCHR(mode)) return "a character device";
  if (S_ISBLK(mode)) return "a block device";
  if (S_ISSOCK(mode)) return "a socket";
  return "not a regular file";
}

// The checks of a store that is only read (StoreOptions::read_only): it must be there, a non-empty regular file.
void check_readable_store(const std::string& path) {
  check_store_name(path);
  struct stat info {};
  if (::stat(path.c_str(), &info) != 0) {
    const int error = errno;
    if (error == ENOENT && !file_exists(path))
      throw StoreError(fmt::format("no results store at '{}' (`shearstudy run` makes one)", path));
    throw StoreError(fmt::format("cannot open results store '{}': {}", path, stat_failure(path, error)));
  }
  if (!S_ISREG(info.st_mode)) {
    if (S_ISDIR(info.st_mode)) throw StoreError(fmt::format("results store '{}' is a directory", path));
    throw StoreError(fmt::format("results store '{}' is {}, not a database file", path, file_type_name(info.st_mode)));
  }
  if (::access(path.c_str(), R_OK) != 0)
    throw StoreError(fmt::format("cannot open results store '{}': the file is not readable ({})", path,
                                 std::strerror(errno)));
  if (info.st_size == 0)
    throw StoreError(fmt::format("'{}' is an empty file, not a results store (`shearstudy run` makes one)", path));
}

}  // namespace

void check_store_location(const std::string& path) {
  namespace fs = std::filesystem;
  check_store_name(path);
  const fs::path file(path);
  fs::path directory = file.parent_path();
  if (directory.empty()) directory = ".";
  struct stat info {};
  const int found = ::stat(path.c_str(), &info) == 0 ? 0 : errno;
  if (found == 0) {
    if (S_ISDIR(info.st_mode)) throw StoreError(fmt::format("results store '{}' is a directory", path));
    if (!S_ISREG(info.st_mode))
      throw StoreError(fmt::format("results store '{}' is {}, not a database file", path, file_type_name(info.st_mode)));
    // SQLite names the -wal and -shm files after the path: two names of one file would each get their own
    // and corrupt the database; and two names would take two writer locks.
    if (info.st_nlink > 1)
      throw StoreError(fmt::format("results store '{}' has {} hard links: SQLite keeps its journal by name, so "
                                   "writing one database under two names can corrupt it; use one name (or a copy)",
                                   path, info.st_nlink));
  } else if (found != ENOENT || file_exists(path)) {
    throw StoreError(fmt::format("cannot open results store '{}': {}", path, stat_failure(path, found)));
  }
  std::error_code error;
  if (!fs::is_directory(directory, error))
    throw StoreError(fmt::format("cannot create results store '{}': directory '{}' does not exist", path,
                                 directory.string()));
  if (::access(directory.c_str(), W_OK | X_OK) != 0)
    throw StoreError(fmt::format("cannot open results store '{}': directory '{}' is not writable (SQLite's WAL "
                                 "mode creates '{}-wal' and '{}-shm' beside the database)",
                                 path, directory.string(), file.filename().string(), file.filename().string()));
  if (file_exists(path) && ::access(path.c_str(), R_OK | W_OK) != 0)
    throw StoreError(fmt::format("cannot open results store '{}': the file is not writable", path));
}

namespace {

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
  state += fmt::format("user_version {}\napplication_id {}\n", pragma_value(db, "user_version"),
                       pragma_value(db, "application_id"));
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

namespace {

// The store's connection, opened after every check that can be made before it: a refused file is left as it was.
Database open_store(const std::string& path, const StoreOptions& options, bool& created) {
  const int file_version = schema_version_of(std::string(kResultsSchema));
  const auto refuse_newer = [&](const StoreIdentity& identity) {
    if (identity.kind == StoreIdentity::Kind::ours && identity.version > file_version)
      throw StoreError(fmt::format("results store '{}' has schema version {}, newer than version {} of {}: use the "
                                   "shearstudy that wrote it, or another database",
                                   path, identity.version, file_version, kResultsSchemaName));
  };
  if (options.read_only) {
    check_readable_store(path);
    Database db(path, options.busy_timeout, OpenMode::read_only);
    const StoreIdentity identity = identify(db);
    if (identity.kind == StoreIdentity::Kind::foreign) throw StoreError(identity.problem);
    if (identity.kind == StoreIdentity::Kind::empty)
      throw StoreError(fmt::format("'{}' is an empty database, not a results store (`shearstudy run` makes one)", path));
    refuse_newer(identity);
    // A store of the version before application_id has every table and view the readers use (version 4 renamed
    // a runs column no reader reads and added the parameters table, which only the tools read).
    const bool current = identity.version == file_version ||
                         (identity.kind == StoreIdentity::Kind::legacy && identity.version == kApplicationIdVersion - 1 &&
                          file_version == kApplicationIdVersion);
    if (!current)
      throw StoreError(fmt::format("results store '{}' has schema version {} of an older shearstudy, and reading "
                                   "does not migrate it: `shearstudy run` of any of its studies does, once",
                                   path, identity.version));
    check_not_damaged(db);
    return db;
  }
  check_store_location(path);
  created = !file_exists(path);
  struct stat info {};
  if (!created && ::stat(path.c_str(), &info) == 0 && info.st_size > 0) {
    // Looked at read-only first: the read-write open below would switch a foreign file to WAL mode.
    Database probe(path, options.busy_timeout, OpenMode::read_only);
    const StoreIdentity identity = identify(probe);
    if (identity.kind == StoreIdentity::Kind::foreign) throw StoreError(identity.problem);
    refuse_newer(identity);
    check_not_damaged(probe);
  }
  return Database(path, options.busy_timeout, OpenMode::read_write);
}

}  // namespace

ResultsStore::ResultsStore(const std::string& path, StoreOptions options)
    : db_(open_store(path, options, created_)), busy_timeout_(options.busy_timeout) {
  try {
    if (!options.read_only) apply_schema();
  } catch (...) {
    // A file this open made and could not fill is removed again, so that a failed creation leaves nothing.
    { Database closing = std::move(db_); }
    struct stat info {};
    if (created_ && ::stat(path.c_str(), &info) == 0 && info.st_size == 0) ::unlink(path.c_str());
    throw;
  }
  struct stat info {};
  if (::stat(path.c_str(), &info) == 0) {
    device_ = info.st_dev;
    inode_ = info.st_ino;
  }
}

void ResultsStore::apply_schema() {
  const std::string schema(kResultsSchema);
  const int file_version = schema_version_of(schema);

  // Opening a store that is up to date writes nothing: `status` and `analyze` then never wait for a study's
  // write lock, and a refused `run` (a changed base, another writer) leaves the file exactly as it was.
  if (schema_is_applied(db_, schema, file_version)) return;

  // Inside the write lock, so that two processes creating the same store do not both see it empty, and a
  // file that changed since open_store() looked at it is judged again.
  const bool was_empty = pragma_value(db_, "page_count") == 0;
  Transaction transaction(db_);
  const StoreIdentity identity = identify(db_, was_empty);
  if (identity.kind == StoreIdentity::Kind::foreign) throw StoreError(identity.problem);
  const std::int64_t db_version = identity.version;
  if (db_version > file_version)
    throw StoreError(fmt::format("results store '{}' has schema version {}, newer than version {} of {}: use the "
                                 "shearstudy that wrote it, or another database",
                                 path(), db_version, file_version, kResultsSchemaName));
  if (identity.kind != StoreIdentity::Kind::empty && db_version < file_version) {
    // Migrations, one per version bump; the schema below then brings views, user_version and application_id
    // up to date.
    // 1 -> 2: the quantity contact_time_number (a column of samples; results rows need nothing).
    if (db_version < 2) db_.exec("alter table samples add column contact_time_number real");
    // 2 -> 3: the analyses kind 'accuracy' in a CHECK constraint, which SQLite cannot alter: the table is
    // renamed here, made anew by the schema below, refilled and dropped.
    if (db_version < 3 && table_exists(db_, "analyses")) db_.exec("alter table analyses rename to analyses_before_v3");
    // 3 -> 4: application_id, set by the schema; the column checkpoint_interval takes its parameter's key; the
    // table `parameters` is new (the schema makes it, apply_schema fills it).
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
  if (identity.kind == StoreIdentity::Kind::empty) db_.use_wal();
}

Database& ResultsStore::recorder() {
  if (!db_.read_only()) return db_;
  if (!recorder_) {
    if (const std::string lost = lost_file_problem(); !lost.empty()) throw StoreError(lost);
    Database writer(path(), busy_timeout_, OpenMode::read_write);
    if (sqlite3_db_readonly(writer.handle(), "main") != 0)
      throw StoreError(fmt::format("results store '{}' is read-only to this process", path()));
    recorder_.emplace(std::move(writer));
  }
  return *recorder_;
}

std::string ResultsStore::lost_file_problem() const {
  struct stat info {};
  if (::stat(path().c_str(), &info) != 0)
    return fmt::format("results store '{}' was deleted while this command had it open: what was written to it "
                       "since is in no file and is lost; run again into a database that stays in place",
                       path());
  if (info.st_dev != device_ || info.st_ino != inode_)
    return fmt::format("results store '{}' was replaced by another file while this command had it open: what was "
                       "written to it since is not in the file now at that path",
                       path());
  return {};
}

std::string run_identity(const std::string& run_spec_json) {
  nlohmann::json run = nlohmann::json::parse(run_spec_json);
  // Wall-clock bookkeeping: when a run checkpoints changes none of its results.
  if (run.is_object()) run.erase("checkpoint_interval_s");
  return run.dump();
}

namespace {

// The base settings as compared between registrations: without those that cannot change a result.
nlohmann::json comparable_base(const std::string& base_json) {
  nlohmann::json base = nlohmann::json::parse(base_json);
  if (base.is_object()) base.erase("checkpoint_interval_s");
  return base;
}

}  // namespace

std::int64_t ResultsStore::register_study(const std::string& name, const std::string& spec_json,
                                          const std::string& base_json, const std::vector<RunSpec>& runs) {
  std::lock_guard lock(mutex_);
  const std::string spec = canonical_in(path(), "study spec", spec_json);
  const std::string base = canonical_in(path(), "study base settings", base_json);
  Transaction transaction(db_);
  auto find = db_.prepare("select id, base from studies where name = ?");
  find.bind(name);
  std::int64_t id = 0;
  if (find.step()) {
    id = find.column_int64(0);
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
    auto stored = db_.prepare("select id, spec from runs where study_id = ? order by id");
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
    db_.prepare(std::string("update studies set spec = ?, base = ?, updated = ") + kNow + " where id = ?")
        .bind(spec)
        .bind(base)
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
  // The stored runs by run_identity(): a run given with another checkpoint interval is the stored run.
  std::map<std::string, RunRow> stored;
  {
    auto all = db_.prepare("select id, status, spec from runs where study_id = ? order by id");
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
  // A database deleted under a running study takes every later result with it: stop at the first.
  if (const std::string lost = lost_file_problem(); !lost.empty()) throw StoreError(lost);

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
