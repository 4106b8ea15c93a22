// The SQLite results store: studies, runs, per-quantity results, downsampled time series and checkpoints.
// schemas/results.sql is the only definition of the database (compiled in); ResultsStore applies it at open and
// writes the rows. Database, Statement and Transaction are thin RAII wrappers over the SQLite C API, in the
// spirit of Nix's SQLite layer: WAL, foreign keys and a busy timeout at open, chained binding, and
// transactions that roll back unless committed.
#pragma once

#include <array>
#include <chrono>
#include <cstddef>
#include <cstdint>
#include <mutex>
#include <optional>
#include <span>
#include <stdexcept>
#include <string>
#include <string_view>
#include <type_traits>
#include <vector>

#include <sys/types.h>

#include "engine/study/run_spec.h"
#include "sim/quantities.h"

struct sqlite3;
struct sqlite3_stmt;

namespace shearstudy {

// Every failure of the store: a one-line message that names the database file.
class StoreError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// ---------------------------------------------------------------------------------------------------------
// SQLite layer

class Statement;

// How a connection opens its file.
enum class OpenMode {
  // Read-write, the file created if missing; WAL journal (readers such as the sqlite3 shell never block the
  // writer, nor it them). An empty file stays empty, in rollback mode, until the store that creates it has
  // committed its schema and calls use_wal(): a creation that fails leaves at most an empty file.
  read_write,
  // SQLITE_OPEN_READONLY: never creates, writes or converts the file. SQLite makes the -wal and -shm files of a
  // WAL database even for a reader; those it made and no one else uses are removed at close. A file this
  // process cannot write, with no -wal beside it (no writer is at work), is read as immutable.
  read_only,
};

// One connection. Opening sets what every connection of shearstudy needs: foreign keys enforced, the journal
// as OpenMode says, and a busy timeout, so that a write that meets another process's write lock waits for it
// instead of failing at once. The path is a file name, never a URI.
class Database {
 public:
  Database(const std::string& path, std::chrono::milliseconds busy_timeout, OpenMode mode = OpenMode::read_write);
  ~Database();
  Database(Database&& other) noexcept;
  Database& operator=(Database&& other) noexcept;
  Database(const Database&) = delete;
  Database& operator=(const Database&) = delete;

  // Runs one or more statements that return nothing of interest.
  void exec(const std::string& sql);
  Statement prepare(std::string_view sql);
  // Switches the journal to WAL (see OpenMode::read_write); a no-op on a database already in WAL mode.
  void use_wal();

  std::int64_t last_insert_rowid() const;
  std::int64_t changes() const;  // rows changed by the last insert, update or delete
  const std::string& path() const { return path_; }
  sqlite3* handle() { return db_; }
  bool read_only() const { return mode_ == OpenMode::read_only; }

  // Throws StoreError naming the file, with SQLite's message for the last error and `context`.
  [[noreturn]] void fail(std::string_view context) const;

 private:
  void close();

  std::string path_;
  sqlite3* db_ = nullptr;
  OpenMode mode_ = OpenMode::read_write;
  bool had_wal_ = true;  // read_only: whether the -wal and -shm files were there before this connection
  bool had_shm_ = true;
};

// One prepared statement. Parameters are bound in order with chained bind() calls:
//   db.prepare("insert into t (a, b) values (?, ?)").bind(1).bind("x").run();
// Doubles that are NaN are stored as NULL (SQLite has no NaN); column_double() reads NULL back as NaN.
class Statement {
 public:
  Statement(Database& db, std::string_view sql);
  ~Statement();
  Statement(Statement&& other) noexcept;
  Statement& operator=(Statement&&) = delete;
  Statement(const Statement&) = delete;
  Statement& operator=(const Statement&) = delete;

  template <typename T>
    requires std::is_integral_v<T>
  Statement& bind(T value) {
    return bind_int64(static_cast<std::int64_t>(value));
  }
  Statement& bind(double value);
  Statement& bind(std::string_view text);
  Statement& bind(const char* text) { return bind(std::string_view(text)); }
  Statement& bind(std::span<const std::byte> blob);
  Statement& bind(std::nullptr_t);
  template <typename T>
  Statement& bind(const std::optional<T>& value) {
    return value ? bind(*value) : bind(nullptr);
  }

  // Advances to the next row: true if there is one, false when the statement is done.
  bool step();
  // Steps to the end: for statements that return no rows.
  void run();
  // Makes the statement reusable: resets it and clears the bindings.
  Statement& reset();

  int column_count() const;
  std::string column_name(int i) const;
  bool column_is_null(int i) const;
  std::int64_t column_int64(int i) const;
  double column_double(int i) const;  // NaN for NULL
  std::string column_text(int i) const;
  std::vector<std::byte> column_blob(int i) const;

 private:
  Statement& bind_int64(std::int64_t value);
  int next_index();

  Database* db_;
  sqlite3_stmt* stmt_ = nullptr;
  int bound_ = 0;
};

// BEGIN IMMEDIATE at construction: the write lock is taken up front, so the busy timeout covers the wait for
// it and a transaction never fails halfway on a lock upgrade. Rolls back in the destructor unless committed.
class Transaction {
 public:
  explicit Transaction(Database& db);
  ~Transaction();
  Transaction(const Transaction&) = delete;
  Transaction& operator=(const Transaction&) = delete;
  void commit();

 private:
  Database& db_;
  bool active_ = true;
};

// ---------------------------------------------------------------------------------------------------------
// The results store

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

// The time series kept per run: more samples are thinned by downsample() before they are stored.
inline constexpr std::size_t kMaxSamplesPerRun = 1000;

// At most max_rows samples, evenly spaced in index, keeping the first and the last.
std::vector<Sample> downsample(std::span<const Sample> samples, std::size_t max_rows);

// Everything a finished run stores, written in one transaction by store_finished_run().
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
  std::vector<Sample> samples;                               // thinned to kMaxSamplesPerRun if longer
};

struct Checkpoint {
  double strain = 0;
  std::int64_t steps = 0;
  std::vector<std::byte> state;
  std::string updated;  // UTC ISO 8601
};

struct StatusCounts {
  std::int64_t pending = 0, running = 0, interrupted = 0, done = 0, not_converged = 0, failed = 0;
  std::int64_t total() const { return pending + running + interrupted + done + not_converged + failed; }
};

struct RunFailure {
  std::int64_t run_id = 0;
  std::string spec_json;
  std::string error;
};

struct StudyStatus {
  std::int64_t id = 0;
  std::string name;
  std::string created;
  std::string code_version;
  StatusCounts counts;
  std::vector<RunFailure> failures;
};

struct StoreOptions {
  // How long a write waits for another process's write lock before it fails. Results of hours of
  // simulation are at stake, so the default is generous.
  std::chrono::milliseconds busy_timeout{std::chrono::minutes(10)};
  // For the commands that only read (status, analyze, refine's analysis): the store must exist, be a results
  // store of the current schema, and is opened with OpenMode::read_only. Nothing is created, migrated or
  // written; a command that records a result asks for recorder().
  bool read_only = false;
};

// The engine's view of the database. Thread-safe: every member locks one mutex, so worker threads may save
// checkpoints while the writer stores finished runs on the same connection.
class ResultsStore {
 public:
  // Opens or creates the database and applies schemas/results.sql. Throws StoreError with a one-line message
  // naming the file when it cannot: a name SQLite would read as something else than a file (":memory:",
  // "file:..."), an unwritable or missing directory, not a regular file, more than one hard link, not an SQLite
  // database, damaged (pragma quick_check), an SQLite file of another application, or a schema version newer
  // than this program's. A file is ours by its application_id (schemas/results.sql); one written before
  // application_id existed (user_version 1-3, application_id 0) is recognised by its tables and migrated. A
  // refused file is left exactly as it was.
  explicit ResultsStore(const std::string& path, StoreOptions options = {});

  // Registers a study, or finds it again. A study of a stored name may grow (more grid points, more replicas):
  // `runs`, the study's runs now, must hold every run stored for it, and its base settings must equal the stored
  // ones (compared as JSON values: key order, spacing and 10000 versus 1e4 do not matter). Settings that cannot
  // change a result (checkpoint_interval_s) may differ. Otherwise StoreError says what changed and nothing is
  // written. The stored study spec and base are then replaced by the new ones. Returns the study id.
  std::int64_t register_study(const std::string& name, const std::string& spec_json, const std::string& base_json,
                              const std::vector<RunSpec>& runs = {});
  std::optional<std::int64_t> find_study(const std::string& name);

  // Inserts the runs that are not there yet, as pending, keyed by their canonical JSON less the settings that
  // cannot change a result (run_identity); existing runs keep their id, status, stored spec and results. Returns every given run, in the given order, with its id and status.
  struct RunRow {
    std::int64_t id = 0;
    std::string status;
    std::string spec_json;  // canonical form
  };
  std::vector<RunRow> sync_runs(std::int64_t study_id, const std::vector<std::string>& run_spec_jsons,
                                std::span<const RunSpec> runs);
  // All runs of a study, by id.
  std::vector<RunRow> runs_of_study(std::int64_t study_id);

  // Throws if the run does not exist or is already finished (done / not_converged).
  void mark_running(std::int64_t run_id);
  // Running -> interrupted (a clean stop, e.g. on SIGINT); does nothing to a run in any other status.
  void mark_interrupted(std::int64_t run_id);
  // Running -> interrupted for every run of the study: what a killed process leaves behind. Call at study
  // start, when this process is the study's only writer. Returns how many runs it changed.
  std::int64_t recover_stale_runs(std::int64_t study_id);

  // Replaces the run's checkpoint, and records its strain and steps in the runs row as progress.
  void save_checkpoint(std::int64_t run_id, double strain, std::int64_t steps, std::span<const std::byte> state);
  std::optional<Checkpoint> load_checkpoint(std::int64_t run_id);
  void delete_checkpoint(std::int64_t run_id);

  // One transaction: the runs row, every results row, the samples, and the checkpoint deleted. A failure
  // anywhere leaves the run as it was.
  void store_finished_run(const FinishedRun& run);
  // Status failed with its reason; the checkpoint is kept (delete_checkpoint() before a retry that should
  // start afresh). Throws if the run is already finished.
  void store_failed_run(std::int64_t run_id, const std::string& reason, std::int64_t steps, double strain);

  // For `shearstudy status`: every study with its run counts by status and its failures with reasons.
  std::vector<StudyStatus> study_status();

  const std::string& path() const { return db_.path(); }
  // For analysis code that reads the views with its own SQL. Not locked: do not share with a writer thread.
  Database& database() { return db_; }
  // A connection that writes, for a command that reads a store and records its result (analyze): db_ itself, or
  // on a read-only store a second connection to the same file, opened at the first call. Throws StoreError
  // when the file cannot be written.
  Database& recorder();

  // Empty while the file this store opened is still the one at its path; otherwise says that it was deleted
  // or replaced (what was written since went to a file no one can open) for the command to report.
  std::string lost_file_problem() const;

 private:
  void apply_schema();

  bool created_ = false;  // set by the open, before db_ is made: this open made the file
  Database db_;
  std::chrono::milliseconds busy_timeout_;
  std::optional<Database> recorder_;  // declared after db_: closed before it
  dev_t device_ = 0;
  ino_t inode_ = 0;
  std::mutex mutex_;
};

// The checks of a path for a results store that will be written, before anything is made there: a plain file
// name, an existing writable directory, no directory, FIFO or device at the path, at most one hard link.
// ResultsStore makes them too; WriterLock makes them first, so that a bad path is reported as such.
void check_store_location(const std::string& path);

// A run's JSON (canonical) less the settings that cannot change its results: runs equal in it are one run.
std::string run_identity(const std::string& run_spec_json);

// The schema's source file, SHEARSTUDY_SOURCE_DIR "/schemas/results.sql". The store does not read it: CMake
// compiles it in. Tests read it to check the compiled-in copy against the file.
std::string results_schema_path();

// The JSON text in the one form the store keys runs by (nlohmann::json's dump: sorted keys, no spaces,
// shortest round-trip numbers). Integers and floats stay distinct (10000 is not 10000.0), so run specs should
// come from one serializer. Throws StoreError if the text is not JSON.
std::string canonical_json(const std::string& json_text);

}  // namespace shearstudy
