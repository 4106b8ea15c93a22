// The SQLite layer of the results store: Database, Statement and Transaction, thin RAII wrappers over the C API
// in the spirit of Nix's SQLite layer: WAL, foreign keys and a busy timeout at open, chained binding, and
// transactions that roll back unless committed. Only engine/store/ (and the tests of this layer) include it:
// every SQL statement of shearstudy is in engine/store/.
#pragma once

#include <chrono>
#include <cstddef>
#include <cstdint>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <type_traits>
#include <vector>

#include "engine/store/store.h"  // StoreError

struct sqlite3;
struct sqlite3_stmt;

namespace shearstudy {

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
  // read_only: whether a -wal was beside the file before this connection (a writer at work, or one that died).
  bool found_wal() const { return had_wal_; }

  // Throws StoreError naming the file, with SQLite's message for the last error and `context`.
  [[noreturn]] void fail(std::string_view context) const;

 private:
  void close();

  std::string path_;
  std::string side_files_;  // read_only: the real path, after which SQLite names the -wal and -shm files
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
  // The value of `source`'s column as it is stored (integer, real, text, blob or NULL): copies rows exactly
  // between databases.
  Statement& bind_column(const Statement& source, int column);

  // Advances to the next row: true if there is one, false when the statement is done.
  bool step();
  // Steps to the end: for statements that return no rows.
  void run();
  // Makes the statement reusable: resets it and clears the bindings.
  Statement& reset();

  int column_count() const;
  std::string column_name(int i) const;
  bool column_is_null(int i) const;
  // The typed reads refuse a value of another type (text or a blob where a number belongs, a real with a
  // fraction where an integer does) with a StoreError that names the column: never a silent 0.
  std::int64_t column_int64(int i) const;
  double column_double(int i) const;  // NaN for NULL
  std::string column_text(int i) const;
  std::vector<std::byte> column_blob(int i) const;
  // The column's storage class and exact bytes (a real by its bits): equal texts mean bitwise equal values.
  std::string column_exact(int i) const;

 private:
  Statement& bind_int64(std::int64_t value);
  int next_index();
  [[noreturn]] void refuse_value(int i, std::string_view expected) const;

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

// Whether the database has a table of that name.
bool table_exists(Database& db, std::string_view name);

// Whether anything is at the path, a dangling symbolic link included (lstat(2)).
bool file_exists(const std::string& path);

}  // namespace shearstudy
