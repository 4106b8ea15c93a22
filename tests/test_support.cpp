// The helpers of test_support.h: temporary directories, child processes (fork and exec, with limits and an
// alarm), directory snapshots and exact reads of a results database.
#include "tests/test_support.h"

#include <fcntl.h>
#include <grp.h>
#include <signal.h>
#include <sqlite3.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <bit>
#include <cmath>
#include <fstream>
#include <sstream>
#include <stdexcept>
#include <thread>
#include <utility>

#include <fmt/format.h>

#include "engine/run/run_simulation.h"
#include "sim/packing.h"
#include "sim/quantities.h"
#include "sim/random.h"

extern char** environ;

namespace shearstudy::testing_support {

// ---- Files

std::string read_file(const fs::path& path) {
  std::ifstream file(path, std::ios::binary);
  std::ostringstream text;
  text << file.rdbuf();
  return text.str();
}

void write_file(const fs::path& path, const std::string& text) {
  std::ofstream file(path, std::ios::binary);
  file << text;
  if (!file) throw std::runtime_error("cannot write " + path.string());
}

std::vector<std::string> lines_of(const std::string& text) {
  std::vector<std::string> lines;
  std::istringstream stream(text);
  for (std::string line; std::getline(stream, line);) lines.push_back(line);
  return lines;
}

TemporaryDirectory::TemporaryDirectory(const std::string& name) {
  static std::atomic<int> made{0};
  path_ = fs::temp_directory_path() / fmt::format("shearstudy_{}_{}_{}", name, ::getpid(), made++);
  fs::remove_all(path_);
  fs::create_directories(path_);
}

TemporaryDirectory::~TemporaryDirectory() {
  std::error_code ignored;  // a test may have left a file it cannot remove; the rest still goes
  fs::remove_all(path_, ignored);
}

fs::path TemporaryDirectory::fresh(const fs::path& name) const {
  const fs::path dir = path_ / name;
  fs::remove_all(dir);
  fs::create_directories(dir);
  return dir;
}

// ---- Processes

int exit_status_of(int wait_status) {
  return WIFEXITED(wait_status) ? WEXITSTATUS(wait_status) : 128 + WTERMSIG(wait_status);
}

ChildProcess::ChildProcess(const std::vector<std::string>& argv, ChildSetup setup) : setup_(std::move(setup)) {
  std::vector<std::string> argv_text = argv;
  std::vector<char*> args;
  for (std::string& arg : argv_text) args.push_back(arg.data());
  args.push_back(nullptr);
  std::vector<std::string> env_text;
  for (char** e = environ; *e; ++e) env_text.emplace_back(*e);
  for (const auto& [name, value] : setup_.environment) env_text.push_back(name + "=" + value);
  ProcessLimits limits = setup_.limits;
#if defined(__SANITIZE_ADDRESS__)
  // AddressSanitizer reserves terabytes of shadow address space, so RLIMIT_AS would stop a sanitized binary
  // before main: its allocator's own limit bounds what the command may hold instead.
  if (limits.address_space != RLIM_INFINITY) {
    const std::string bound = "malloc_limit_mb=" + std::to_string(limits.address_space >> 20);
    auto asan = std::find_if(env_text.begin(), env_text.end(), [](const std::string& e) { return e.starts_with("ASAN_OPTIONS="); });
    if (asan == env_text.end()) env_text.push_back("ASAN_OPTIONS=" + bound);
    else *asan += ":" + bound;
    limits.address_space = RLIM_INFINITY;
  }
#endif
  std::vector<char*> env;
  for (std::string& e : env_text) env.push_back(e.data());
  env.push_back(nullptr);
  const std::string cwd = setup_.cwd.string(), out_path = setup_.out.string(), err_path = setup_.err.string();

  pid_ = ::fork();
  if (pid_ < 0) throw std::runtime_error("fork failed");
  if (pid_ == 0) {
    // Only async-signal-safe calls between fork and exec.
    const int in = ::open("/dev/null", O_RDONLY);
    const int out = ::open(out_path.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    const int err = ::open(err_path.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    if (in < 0 || out < 0 || err < 0 || (!cwd.empty() && ::chdir(cwd.c_str()) != 0)) ::_exit(126);
    ::dup2(in, STDIN_FILENO);
    ::dup2(out, STDOUT_FILENO);
    ::dup2(err, STDERR_FILENO);
    // SIGPIPE as a user's shell leaves it: a test runner may ignore it, and the child would inherit that.
    struct sigaction default_action {};
    default_action.sa_handler = SIG_DFL;
    ::sigaction(SIGPIPE, &default_action, nullptr);
    if (limits.address_space != RLIM_INFINITY) {
      const struct rlimit limit {limits.address_space, limits.address_space};
      if (::setrlimit(RLIMIT_AS, &limit) != 0) ::_exit(126);
    }
    if (limits.file_size != RLIM_INFINITY) {
      const struct rlimit limit {limits.file_size, limits.file_size};
      if (::setrlimit(RLIMIT_FSIZE, &limit) != 0) ::_exit(126);
    }
    if (limits.user) {
      const gid_t group = static_cast<gid_t>(*limits.user);
      if (::setgroups(1, &group) != 0 || ::setgid(group) != 0 || ::setuid(*limits.user) != 0) ::_exit(126);
    }
    if (limits.alarm_s > 0) ::alarm(limits.alarm_s);
    ::execve(args[0], args.data(), env.data());
    ::_exit(127);
  }
}

ChildProcess::~ChildProcess() {
  if (status_) return;
  ::kill(pid_, SIGKILL);
  ::waitpid(pid_, nullptr, 0);
}

bool ChildProcess::running() {
  if (status_) return false;
  int wait_status = 0;
  if (::waitpid(pid_, &wait_status, WNOHANG) != pid_) return true;
  status_ = exit_status_of(wait_status);
  return false;
}

int ChildProcess::wait() {
  if (!status_) {
    int wait_status = 0;
    ::waitpid(pid_, &wait_status, 0);
    status_ = exit_status_of(wait_status);
  }
  return *status_;
}

int ChildProcess::wait(std::chrono::seconds timeout) {
  const auto deadline = std::chrono::steady_clock::now() + timeout;
  while (running() && std::chrono::steady_clock::now() < deadline)
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  return status_.value_or(-1);
}

void ChildProcess::signal(int number) const { ::kill(pid_, number); }

ProcessResult run_process(const std::vector<std::string>& argv, const fs::path& cwd, const ProcessLimits& limits) {
  ChildProcess child(argv, {.cwd = cwd, .out = cwd.string() + ".stdout", .err = cwd.string() + ".stderr",
                            .limits = limits});
  ProcessResult result;
  result.status = child.wait();
  result.out = child.out();
  result.err = child.err();
  return result;
}

ProcessResult run_binary(const std::vector<std::string>& args, const fs::path& cwd, const ProcessLimits& limits) {
  std::vector<std::string> argv{SHEARSTUDY_BINARY};
  argv.insert(argv.end(), args.begin(), args.end());
  return run_process(argv, cwd, limits);
}

// ---- A directory, byte for byte

namespace {

void add_directory_state(const fs::path& root, const fs::path& directory, std::map<std::string, std::string>& state) {
  for (const auto& entry : fs::directory_iterator(directory)) {
    const std::string name = entry.path().lexically_relative(root).string();
    struct stat info {};
    if (::lstat(entry.path().c_str(), &info) != 0) {
      state[name] = "<vanished>";
      continue;
    }
    const std::string mode = std::to_string(info.st_mode & 07777);
    if (S_ISLNK(info.st_mode)) {
      state[name] = "link -> " + fs::read_symlink(entry.path()).string();
    } else if (S_ISDIR(info.st_mode)) {
      state[name] = "<directory " + mode + ">";
      add_directory_state(root, entry.path(), state);
    } else if (S_ISREG(info.st_mode)) {
      state[name] = "file " + mode + ": " + read_file(entry.path());
    } else {
      state[name] = "<special " + mode + ">";
    }
  }
}

}  // namespace

std::map<std::string, std::string> directory_state(const fs::path& root) {
  std::map<std::string, std::string> state;
  add_directory_state(root, root, state);
  return state;
}

std::vector<std::string> changes(const std::map<std::string, std::string>& before,
                                 const std::map<std::string, std::string>& after) {
  std::vector<std::string> changed;
  for (const auto& [name, content] : after) {
    const auto old = before.find(name);
    if (old == before.end()) changed.push_back(name + " was created");
    else if (old->second != content) changed.push_back(name + " changed");
  }
  for (const auto& [name, content] : before)
    if (!after.contains(name)) changed.push_back(name + " was removed");
  return changed;
}

// ---- A results database, read exactly

std::optional<std::vector<std::string>> query(const fs::path& db_path, const std::string& sql) {
  sqlite3* db = nullptr;
  if (sqlite3_open_v2(db_path.c_str(), &db, SQLITE_OPEN_READONLY, nullptr) != SQLITE_OK) {
    sqlite3_close(db);
    return std::nullopt;
  }
  sqlite3_busy_timeout(db, 10000);  // a study may be writing it
  sqlite3_stmt* statement = nullptr;
  std::optional<std::vector<std::string>> rows;
  if (sqlite3_prepare_v2(db, sql.c_str(), -1, &statement, nullptr) == SQLITE_OK) {
    rows.emplace();
    int rc = 0;
    while ((rc = sqlite3_step(statement)) == SQLITE_ROW) {
      std::string row;
      for (int i = 0; i < sqlite3_column_count(statement); ++i) {
        if (i > 0) row += " | ";
        switch (sqlite3_column_type(statement, i)) {
          case SQLITE_INTEGER: row += std::to_string(sqlite3_column_int64(statement, i)); break;
          case SQLITE_FLOAT: {
            const double value = sqlite3_column_double(statement, i);
            row += fmt::format("{}#{:016x}", value, std::bit_cast<std::uint64_t>(value));
            break;
          }
          case SQLITE_NULL: row += "NULL"; break;
          case SQLITE_BLOB:
            row.append(static_cast<const char*>(sqlite3_column_blob(statement, i)),
                       static_cast<std::size_t>(sqlite3_column_bytes(statement, i)));
            break;
          default: row += reinterpret_cast<const char*>(sqlite3_column_text(statement, i)); break;
        }
      }
      rows->push_back(std::move(row));
    }
    if (rc != SQLITE_DONE) rows.reset();
  }
  sqlite3_finalize(statement);
  sqlite3_close(db);
  return rows;
}

std::vector<std::string> dump(const fs::path& db_path, const std::string& sql) {
  std::optional<std::vector<std::string>> rows = query(db_path, sql);
  if (!rows) throw std::runtime_error(fmt::format("cannot read {}: {}", db_path.string(), sql));
  return std::move(*rows);
}

std::int64_t count(const fs::path& db_path, const std::string& sql) { return std::stoll(dump(db_path, sql).at(0)); }

std::vector<std::string> stored_results(const fs::path& db_path, const std::string& where) {
  std::vector<std::string> rows = dump(db_path, fmt::format("select r.spec, r.status, r.N, r.steps, r.total_strain, "
                                                            "r.steady_state_start_strain, r.energy_balance, "
                                                            "r.energy_balance_err, r.error from runs r where {} "
                                                            "order by r.spec",
                                                            where));
  for (std::string& row : dump(db_path, fmt::format("select r.spec, q.quantity, q.mean, q.stderr, q.n_eff, q.stddev "
                                                    "from results q join runs r on r.id = q.run_id where {} order by "
                                                    "r.spec, q.quantity",
                                                    where)))
    rows.push_back(std::move(row));
  std::string columns = "r.spec, s.sample_index, s.strain";
  for (const QuantityInfo& q : kQuantities) columns += fmt::format(", s.{}", q.name);
  for (std::string& row : dump(db_path, fmt::format("select {} from samples s join runs r on r.id = s.run_id where {} "
                                                    "order by r.spec, s.sample_index",
                                                    columns, where)))
    rows.push_back(std::move(row));
  return rows;
}

::testing::AssertionResult same_rows(const std::vector<std::string>& actual, const std::vector<std::string>& expected) {
  for (std::size_t i = 0; i < std::min(actual.size(), expected.size()); ++i)
    if (actual[i] != expected[i])
      return ::testing::AssertionFailure() << "row " << i << " differs:\n  " << actual[i] << "\nexpected\n  " << expected[i];
  if (actual.size() != expected.size())
    return ::testing::AssertionFailure() << actual.size() << " rows, expected " << expected.size();
  return ::testing::AssertionSuccess();
}

std::string execute(const fs::path& db_path, const std::string& statements) {
  sqlite3* db = nullptr;
  std::optional<std::string> first;
  const auto keep_first = [](void* kept, int columns, char** values, char**) {
    auto& value = *static_cast<std::optional<std::string>*>(kept);
    if (!value && columns > 0) value = values[0] ? values[0] : "";
    return 0;
  };
  const bool ok = sqlite3_open(db_path.c_str(), &db) == SQLITE_OK &&
                  sqlite3_exec(db, statements.c_str(), keep_first, &first, nullptr) == SQLITE_OK;
  const std::string message = db ? sqlite3_errmsg(db) : "out of memory";
  sqlite3_close(db);
  if (!ok) throw std::runtime_error(fmt::format("{}: {}: {}", db_path.string(), statements, message));
  return first.value_or("");
}

// ---- Scenes and studies

Simulation elastic_gas(SceneParams scene, std::uint64_t velocity_seed) {
  scene.restitution = 1.0;
  scene.friction = 0.0;
  PackingResult packed = build_packing(scene);
  Random random(velocity_seed);
  Particles& p = packed.particles;
  for (std::size_t i = 0; i < p.size(); ++i) {
    p.ux[i] = random.uniform(-1.0, 1.0);
    p.uy[i] = random.uniform(-1.0, 1.0);
    p.uz[i] = random.uniform(-1.0, 1.0);
  }
  return Simulation(scene, std::move(p), 0.0);
}

double relative_peculiar_momentum(const Particles& p) {
  double px = 0.0, py = 0.0, pz = 0.0, scale = 0.0;
  for (std::size_t i = 0; i < p.size(); ++i) {
    px += p.mass[i] * p.ux[i];
    py += p.mass[i] * p.uy[i];
    pz += p.mass[i] * p.uz[i];
    scale += p.mass[i] * std::sqrt(p.ux[i] * p.ux[i] + p.uy[i] * p.uy[i] + p.uz[i] * p.uz[i]);
  }
  return scale > 0.0 ? std::sqrt(px * px + py * py + pz * pz) / scale : 0.0;
}

nlohmann::json tiny_study(const std::string& name, const nlohmann::json& C_values, const nlohmann::json& kstar_values) {
  return {{"name", name},
          {"base",
           {{"box", 4}, {"max_strain", 2}, {"min_strain", 0.5}, {"sample_interval", 0.05}, {"check_interval", 0.25},
            {"min_samples", 5}, {"target_error", 0.05}}},
          {"grids", nlohmann::json::array({{{"C", C_values}, {"kstar", kstar_values}}})}};
}

StudyRunHooks stop_past_strain(std::atomic<bool>& stop, double strain) {
  StudyRunHooks hooks;
  hooks.stop_flag = &stop;
  hooks.simulate = [&stop, strain](const RunSpec& spec, const RunControl& control) {
    RunControl wrapped = control;
    wrapped.on_progress = [&stop, strain, inner = control.on_progress](double at, const SteadyStateAssessment& a) {
      if (inner) inner(at, a);
      if (at >= strain) stop.store(true);
    };
    return run_simulation(spec, wrapped);
  };
  return hooks;
}

void complete_finished_run(FinishedRun& run, const RunSpec& spec) {
  const double interval = spec.sample_interval_strain;
  if (run.particle_count <= 0) run.particle_count = 100;
  if (!(run.total_strain > 0)) run.total_strain = 10.0;
  if (run.steps <= 0) run.steps = std::max<std::int64_t>(1, std::llround(10.0 * run.total_strain / interval));
  const double h = run.total_strain / static_cast<double>(run.steps);
  const std::int64_t per = std::max<std::int64_t>(1, std::llround(interval / h));
  const std::int64_t taken = (run.steps + per - 1) / per;
  const auto count = std::min<std::int64_t>(taken, static_cast<std::int64_t>(kMaxSamplesPerRun));
  const std::vector<Sample> given = run.samples;
  run.samples.clear();
  for (std::int64_t i = 0; i < count; ++i) {
    const std::int64_t index = count == taken ? i : i * (taken - 1) / (count - 1);
    Sample& s = run.samples.emplace_back();
    if (!given.empty()) {
      s = given[static_cast<std::size_t>(i) % given.size()];
    } else {
      for (std::size_t q = 0; q < kQuantityCount; ++q) s.values[q] = run.quantities[q].mean;
    }
    s.strain = i + 1 == count ? run.total_strain
                              : static_cast<double>(std::min((index + 1) * per, run.steps)) * h;
  }
  if (run.steady_state_start_strain > run.total_strain) run.steady_state_start_strain = run.samples.front().strain;
}

RunOutcome converged_outcome(const RunSpec& spec, double strain, const std::array<double, kQuantityCount>& mean,
                             const std::array<double, kQuantityCount>& err) {
  RunOutcome out;
  out.end = RunEnd::converged;
  out.particles = 100;
  // A sample every 10 steps of strain sample_interval / 10, as run_simulation takes them, each at the means.
  constexpr std::int64_t kStepsPerSample = 10;
  const double step_strain = spec.sample_interval_strain / static_cast<double>(kStepsPerSample);
  const auto samples = std::max<std::int64_t>(1, std::llround(strain / spec.sample_interval_strain));
  out.steps = samples * kStepsPerSample;
  for (std::int64_t k = 1; k <= samples; ++k) {
    Sample& s = out.samples.emplace_back();
    s.strain = static_cast<double>(k * kStepsPerSample) * step_strain;
    s.values = mean;
  }
  out.strain = out.samples.back().strain;
  out.assessment.cut = 0;
  out.assessment.cut_strain = out.samples.front().strain;
  out.assessment.converged = true;
  out.assessment.estimates.resize(kQuantityCount);
  for (std::size_t q = 0; q < kQuantityCount; ++q) {
    Estimate& e = out.assessment.estimates[q];
    e.mean = mean[q];
    e.standard_error = err[q];
    e.n_eff = 100;
    e.stddev = 10.0 * err[q];
    e.n = 1000;
  }
  out.energy_balance.mean = 0.0;
  out.energy_balance.standard_error = 1e-3;
  return out;
}

}  // namespace shearstudy::testing_support
