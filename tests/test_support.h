// What the tests share: a temporary directory of their own, the real binary (or any program) run as a child
// process with its exit status and output, a directory's state byte for byte (to check that a command left it
// unchanged), a results database read exactly (reals by their bits), an elastic gas and its momentum, and the
// tiny study and stop hook of the tests that run whole studies. Implemented in test_support.cpp.
#pragma once

#if !defined(SHEARSTUDY_BINARY) || !defined(SHEARSTUDY_TEST_DATA) || !defined(SHEARSTUDY_SOURCE_DIR) || \
    !defined(SHEARSTUDY_PYTHON)
#error "SHEARSTUDY_BINARY, SHEARSTUDY_TEST_DATA, SHEARSTUDY_SOURCE_DIR and SHEARSTUDY_PYTHON must name the binary, tests/, the source tree and python3 (CMake defines them)"
#endif

#include <gtest/gtest.h>
#include <sys/resource.h>
#include <sys/types.h>

#include <array>
#include <atomic>
#include <chrono>
#include <cstdint>
#include <filesystem>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "engine/cli/commands.h"
#include "engine/store/store.h"
#include "sim/particles.h"
#include "sim/scene.h"
#include "sim/simulation.h"

namespace shearstudy::testing_support {

namespace fs = std::filesystem;

// ---- Files

std::string read_file(const fs::path& path);
void write_file(const fs::path& path, const std::string& text);
std::vector<std::string> lines_of(const std::string& text);

// A fresh directory shearstudy_<name>_<pid>_<k> under the system's temporary directory, removed with
// everything in it when this goes. The pid and k keep tests that run side by side (CTest starts each test in a
// process of its own) and fixtures within one process apart.
class TemporaryDirectory {
 public:
  explicit TemporaryDirectory(const std::string& name);
  ~TemporaryDirectory();
  TemporaryDirectory(const TemporaryDirectory&) = delete;
  TemporaryDirectory& operator=(const TemporaryDirectory&) = delete;

  const fs::path& path() const { return path_; }
  fs::path operator/(const fs::path& name) const { return path_ / name; }
  // The empty directory `name` inside this one (emptied if it was there).
  fs::path fresh(const fs::path& name) const;

 private:
  fs::path path_;
};

// ---- Processes

// What waitpid() reports as a shell does: the exit status, or 128 + the signal that ended the process.
int exit_status_of(int wait_status);

struct ProcessLimits {
  unsigned alarm_s = 60;                 // SIGALRM ends a command that would hang or start a long job by mistake; 0: none
  rlim_t address_space = RLIM_INFINITY;  // RLIMIT_AS: a command that would read without bound fails instead
  rlim_t file_size = RLIM_INFINITY;      // RLIMIT_FSIZE (ulimit -f): a write that crosses it fails
  std::optional<uid_t> user{};           // run as this user (and its group of the same number); root only
};

// Where a child process runs and what it may do. Its stdin is /dev/null.
struct ChildSetup {
  fs::path cwd{};         // its working directory; empty: the test's own
  fs::path out{}, err{};  // the files its stdout and stderr go to
  ProcessLimits limits{};
  std::map<std::string, std::string> environment{};  // added to the test process's own
};

// A program started from `argv` (argv[0] its path; no PATH search). Killed with SIGKILL when this goes before
// the program ended, so that a failed assertion leaves nothing running.
class ChildProcess {
 public:
  ChildProcess(const std::vector<std::string>& argv, ChildSetup setup);
  ~ChildProcess();
  ChildProcess(const ChildProcess&) = delete;
  ChildProcess& operator=(const ChildProcess&) = delete;

  pid_t pid() const { return pid_; }
  bool running();
  // The exit status (exit_status_of), waiting as long as it takes.
  int wait();
  // The exit status, or -1 if it was still running after `timeout` (it is then killed when this goes).
  int wait(std::chrono::seconds timeout);
  void signal(int number) const;
  std::string out() const { return read_file(setup_.out); }
  std::string err() const { return read_file(setup_.err); }

 private:
  ChildSetup setup_;
  pid_t pid_ = -1;
  std::optional<int> status_;
};

struct ProcessResult {
  int status = -1;  // the exit status, or 128 + the signal that ended the process
  std::string out, err;
};

// Runs `argv` (argv[0] a path) in `cwd` to its end. stdout and stderr go to CWD.stdout and CWD.stderr, beside
// `cwd` and not in it, so that they do not change what a test compares.
ProcessResult run_process(const std::vector<std::string>& argv, const fs::path& cwd, const ProcessLimits& limits = {});
// The same for the shearstudy binary (SHEARSTUDY_BINARY) with `args`.
ProcessResult run_binary(const std::vector<std::string>& args, const fs::path& cwd, const ProcessLimits& limits = {});

// ---- A directory, byte for byte

// Every entry under `root`, by relative path: a file's mode and bytes, a symbolic link's target, a
// directory, FIFO or other file by its type. Links are not followed (a loop of them is just two links).
std::map<std::string, std::string> directory_state(const fs::path& root);

// What differs between two directory_state()s, one line per entry: "NAME was created", "changed", "removed".
std::vector<std::string> changes(const std::map<std::string, std::string>& before,
                                 const std::map<std::string, std::string>& after);

// ---- A results database, read exactly

// One text per row of `sql`, its columns joined by " | ", every value exact: reals as "value#bits" (so that
// equal texts mean bitwise equal rows), NULL as "NULL". On a read-only connection of its own that waits for a
// writer; nothing when the database or a table is not there (yet) or the query fails.
std::optional<std::vector<std::string>> query(const fs::path& db_path, const std::string& sql);
// The same, throwing std::runtime_error instead of returning nothing.
std::vector<std::string> dump(const fs::path& db_path, const std::string& sql);
// The first column of the first row of `sql` as a number (a count(*)); throws as dump().
std::int64_t count(const fs::path& db_path, const std::string& sql);

// Everything a finished run stores that depends neither on wall time nor on where, when and in which order it
// ran, keyed by run spec, for the runs (alias r) that `where` selects.
std::vector<std::string> stored_results(const fs::path& db_path, const std::string& where = "1");

// Equal row lists, or a message with the first row that differs (whole dumps would drown the output).
::testing::AssertionResult same_rows(const std::vector<std::string>& actual, const std::vector<std::string>& expected);

// Runs `statements` on a read-write connection (the database created if missing) and returns the first column
// of the first row any of them gave ("" for none); throws std::runtime_error naming the statement on an error.
std::string execute(const fs::path& db_path, const std::string& statements);

// ---- Scenes and studies

// An elastic frictionless gas without shear (e = 1, mu = 0, shear rate 0): `scene` packed, every velocity
// component uniform in [-1, 1] from Random(velocity_seed). Nothing puts energy in or takes it out.
Simulation elastic_gas(SceneParams scene, std::uint64_t velocity_seed);

// |sum m u'| / sum m |u'|: zero up to round-off, since pair forces cancel and m du'_x/dt = -m gammadot u'_y
// only turns the (zero) y momentum into x momentum.
double relative_peculiar_momentum(const Particles& p);

// A study small enough to run in well under a second: ~60 particles, two units of strain, soft contacts.
nlohmann::json tiny_study(const std::string& name, const nlohmann::json& C_values, const nlohmann::json& kstar_values);

// Hooks that stop a study as a signal would: `stop` is set by the first run to pass `strain`, while runs are in
// progress, and every running run then checkpoints.
StudyRunHooks stop_past_strain(std::atomic<bool>& stop, double strain);

// A FinishedRun made up by a test, made whole as the store checks a finished run: particles, steps and strain
// where it has none (100 particles, strain 10, 10 steps per sample interval of `spec`), and its samples as many as
// its steps make at the sample interval of `spec`, from one interval in to its strain (thinned to 1000 as
// store_finished_run would), each with the values of the test's own samples in turn, or the run's means.
void complete_finished_run(FinishedRun& run, const RunSpec& spec);

// What a stand-in simulation returns: a converged run of `spec` of 100 particles to `strain` (rounded to whole
// sample intervals of 10 steps each), every quantity q at mean[q] +- err[q] (n_eff 100, so stddev 10 err[q]; every
// sample at the means, so that the stored run is whole), the energy balance 0 +- 1e-3.
RunOutcome converged_outcome(const RunSpec& spec, double strain, const std::array<double, kQuantityCount>& mean,
                             const std::array<double, kQuantityCount>& err);

}  // namespace shearstudy::testing_support
