// Fixtures of the tests that run whole studies or the binary (test_study_runner, test_mpi, test_faults,
// test_cli): a tiny study; the rows a results database holds as texts that are equal only when the rows are
// bitwise equal (reals by their bits), to compare the stores of two study runs (one process and MPI, one and
// two threads, interrupted and not); a child process's exit status.
#pragma once

#include <sqlite3.h>
#include <sys/wait.h>

#include <bit>
#include <cstdint>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "sim/quantities.h"

namespace shearstudy::testing_support {

// A study small enough to run in well under a second: ~60 particles, two units of strain, soft contacts.
inline nlohmann::json tiny_study(const std::string& name, const nlohmann::json& C_values,
                                 const nlohmann::json& kstar_values) {
  return {{"name", name},
          {"base",
           {{"box", 4}, {"max_strain", 2}, {"min_strain", 0.5}, {"sample_interval", 0.05}, {"check_interval", 0.25},
            {"min_samples", 5}, {"target_error", 0.05}}},
          {"grids", nlohmann::json::array({{{"C", C_values}, {"kstar", kstar_values}}})}};
}

// One text per row of `sql`, every value exact: reals by their bits.
inline std::vector<std::string> dump(const std::string& db_path, const std::string& sql) {
  sqlite3* db = nullptr;
  if (sqlite3_open_v2(db_path.c_str(), &db, SQLITE_OPEN_READONLY, nullptr) != SQLITE_OK) {
    sqlite3_close(db);
    throw std::runtime_error("cannot open " + db_path);
  }
  sqlite3_busy_timeout(db, 10000);  // a study may be writing it
  sqlite3_stmt* statement = nullptr;
  if (sqlite3_prepare_v2(db, sql.c_str(), -1, &statement, nullptr) != SQLITE_OK) {
    const std::string message = sqlite3_errmsg(db);
    sqlite3_close(db);
    throw std::runtime_error(message + " in " + sql);
  }
  std::vector<std::string> rows;
  while (sqlite3_step(statement) == SQLITE_ROW) {
    std::string row;
    for (int i = 0; i < sqlite3_column_count(statement); ++i) {
      switch (sqlite3_column_type(statement, i)) {
        case SQLITE_INTEGER: row += std::to_string(sqlite3_column_int64(statement, i)); break;
        case SQLITE_FLOAT: {
          const double value = sqlite3_column_double(statement, i);
          row += fmt::format("{}#{:016x}", value, std::bit_cast<std::uint64_t>(value));
          break;
        }
        case SQLITE_NULL: row += "NULL"; break;
        default: row += reinterpret_cast<const char*>(sqlite3_column_text(statement, i)); break;
      }
      row += " | ";
    }
    rows.push_back(std::move(row));
  }
  sqlite3_finalize(statement);
  sqlite3_close(db);
  return rows;
}

inline std::int64_t count(const std::string& db_path, const std::string& sql) {
  return std::stoll(dump(db_path, sql).at(0));
}

// Everything a finished run stores that depends neither on wall time nor on where, when and in which order it
// ran, keyed by run spec.
inline std::vector<std::string> stored_results(const std::string& db_path) {
  std::vector<std::string> rows = dump(db_path,
                                       "select r.spec, r.status, r.N, r.steps, r.total_strain, "
                                       "r.steady_state_start_strain, r.energy_balance, r.energy_balance_err, r.error "
                                       "from runs r order by r.spec");
  for (std::string& row : dump(db_path,
                               "select r.spec, q.quantity, q.mean, q.stderr, q.n_eff, q.stddev from results q join "
                               "runs r on r.id = q.run_id order by r.spec, q.quantity"))
    rows.push_back(std::move(row));
  std::string columns = "r.spec, s.sample_index, s.strain";
  for (const QuantityInfo& q : kQuantities) columns += fmt::format(", s.{}", q.name);
  for (std::string& row : dump(db_path, fmt::format("select {} from samples s join runs r on r.id = s.run_id order "
                                                    "by r.spec, s.sample_index",
                                                    columns)))
    rows.push_back(std::move(row));
  return rows;
}

// What waitpid() reports as a shell does: the exit status, or 128 + the signal that ended the process.
inline int exit_status_of(int wait_status) {
  return WIFEXITED(wait_status) ? WEXITSTATUS(wait_status) : 128 + WTERMSIG(wait_status);
}

}  // namespace shearstudy::testing_support
