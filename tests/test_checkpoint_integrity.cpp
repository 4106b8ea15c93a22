// Damaged and misplaced checkpoints are never trusted. In-process: the envelope (every flipped byte seen; a
// truncated, unsealed, foreign or other-format blob named as such) and the validation in
// Simulation::restore_state and open_checkpoint (each kind of inconsistent state refused with its reason, without
// a crash or an unbounded allocation). Through the real binary (SHEARSTUDY_BINARY): an interrupted study whose
// checkpoint was damaged, moved to another run, or resealed around a NaN or an out-of-range index is rerun; the
// damaged run restarts with a warning naming it and the reason, and the study ends with the uninterrupted
// results, bitwise.
#include <fcntl.h>
#include <gtest/gtest.h>
#include <sqlite3.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <functional>
#include <limits>
#include <numbers>
#include <optional>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "engine/run/checkpoint.h"
#include "engine/run/run_simulation.h"
#include "engine/study/study.h"
#include "engine/cli/commands.h"
#include "tests/test_support.h"


namespace shearstudy {
namespace {

namespace fs = std::filesystem;
using json = nlohmann::json;

// ---------------------------------------------------------------------------------------------------------
// Checkpoints to damage, and the damage.

// A study of two short runs (~60 particles) that cannot converge before strain 1.5, so that a run stopped at
// strain 1 is mid-run.
const json kStudy = {{"name", "integrity"},
                     {"base",
                      {{"box", 4}, {"kstar", 2e3}, {"max_strain", 3}, {"min_strain", 1.5}, {"sample_interval", 0.05},
                       {"check_interval", 0.25}, {"min_samples", 5}, {"target_error", 0.05}}},
                     {"grids", json::array({{{"C", {0.45, 0.55}}}})}};

RunSpec study_run(std::size_t index) { return parse_study(kStudy).study.value().runs.at(index); }

// A checkpoint of the first run at strain 0.5, as the runner receives it.
RunCheckpoint mid_run_checkpoint(const RunSpec& spec = study_run(0)) {
  std::optional<RunCheckpoint> taken;
  std::atomic<bool> stop{false};
  RunControl control;
  control.stop_requested = &stop;
  control.on_progress = [&](double strain, const SteadyStateAssessment&) {
    if (strain >= 0.5) stop.store(true);
  };
  control.on_checkpoint = [&](const RunCheckpoint& c) { taken = c; };
  const RunOutcome outcome = run_simulation(spec, control);
  if (outcome.end != RunEnd::interrupted || !taken) throw std::runtime_error("the run was not interrupted");
  return *taken;
}

// A vector as Simulation::save_state writes it: its length, then its elements.
template <class V>
std::string vector_bytes(const V& v) {
  std::string out(sizeof(std::uint64_t), '\0');
  const std::uint64_t n = v.size();
  std::memcpy(out.data(), &n, sizeof n);
  out.append(reinterpret_cast<const char*>(v.data()), v.size() * sizeof(v[0]));
  return out;
}

// Where `v` is written in `state` (its length first); throws unless exactly once.
template <class V>
std::size_t offset_of(const std::string& state, const V& v) {
  const std::string bytes = vector_bytes(v);
  const std::size_t at = state.find(bytes);
  if (at == std::string::npos || state.find(bytes, at + 1) != std::string::npos)
    throw std::runtime_error("the array is not in the state exactly once");
  return at;
}

// The state with `v` replaced by `changed` (of the same length).
template <class V>
std::string with_array(std::string state, const V& v, const V& changed) {
  const std::size_t at = offset_of(state, v);
  state.replace(at, vector_bytes(v).size(), vector_bytes(changed));
  return state;
}

// The checkpoint sealed again around a changed state: the checksum holds, the content does not.
std::string resealed(RunCheckpoint checkpoint, const std::function<std::string(const Simulation&)>& change) {
  checkpoint.simulation_state = change(Simulation::restore_state(checkpoint.simulation_state));
  return checkpoint.serialize();
}

std::string nan_position(const Simulation& sim) {
  Simulation changed = sim;
  changed.particles().x[7] = std::numeric_limits<double>::quiet_NaN();
  return changed.save_state();
}

std::string pair_index_out_of_range(const Simulation& sim) {
  auto second = sim.neighbors().second;
  second[second.size() / 2] = static_cast<std::uint32_t>(sim.particles().size() + 3);
  return with_array(sim.save_state(), sim.neighbors().second, second);
}

// What open_checkpoint says about `stored`, or "" if it accepts it.
std::string refusal(const std::string& stored, const RunSpec& spec = study_run(0)) {
  try {
    open_checkpoint(stored, spec);
    return "";
  } catch (const CheckpointError& error) {
    return error.what();
  }
}

// What restore_state says about `state`, or "" if it accepts it.
std::string restore_refusal(const std::string& state) {
  try {
    Simulation::restore_state(state);
    return "";
  } catch (const std::runtime_error& error) {
    return error.what();
  }
}

const RunCheckpoint& checkpoint() {
  static const RunCheckpoint c = mid_run_checkpoint();
  return c;
}

#define EXPECT_CONTAINS(text, part) EXPECT_NE(std::string(text).find(part), std::string::npos) << (text)

// ---------------------------------------------------------------------------------------------------------
// The envelope.

TEST(CheckpointEnvelope, RoundTripsEveryFieldAndTheRun) {
  const RunCheckpoint& c = checkpoint();
  const RunCheckpoint back = open_checkpoint(c.serialize(), study_run(0));
  EXPECT_EQ(back.simulation_state, c.simulation_state);
  ASSERT_EQ(back.samples.size(), c.samples.size());
  EXPECT_EQ(std::memcmp(back.samples.data(), c.samples.data(), c.samples.size() * sizeof(Sample)), 0);
  EXPECT_EQ(back.packing_seconds, c.packing_seconds);
  EXPECT_EQ(back.shearing_seconds, c.shearing_seconds);
  EXPECT_EQ(back.run_identity, run_identity(study_run(0)));
  EXPECT_NE(run_identity(study_run(0)), run_identity(study_run(1)));
}

TEST(CheckpointEnvelope, EveryFlippedByteIsDetected) {
  const std::string sealed = checkpoint().serialize();
  for (std::size_t at = 0; at < sealed.size(); ++at) {
    std::string damaged = sealed;
    damaged[at] = static_cast<char>(damaged[at] ^ 0x10);
    EXPECT_THROW(RunCheckpoint::deserialize(damaged), CheckpointError) << "byte " << at;
  }
}

TEST(CheckpointEnvelope, TruncatedAndExtendedBlobsAreNamed) {
  const std::string sealed = checkpoint().serialize();
  for (std::size_t size : {std::size_t{0}, std::size_t{7}, std::size_t{20}, sealed.size() / 2, sealed.size() - 1})
    EXPECT_CONTAINS(refusal(sealed.substr(0, size)), "it ") << size;
  EXPECT_CONTAINS(refusal(sealed.substr(0, sealed.size() / 2)), "truncated");
  EXPECT_CONTAINS(refusal(sealed + "x"), "truncated or extended");
}

TEST(CheckpointEnvelope, CheckpointOfTheFormatBeforeTheEnvelopeIsUnverifiable) {
  const std::string sealed = checkpoint().serialize();
  const std::string unsealed(unseal_checkpoint(sealed).payload);
  EXPECT_CONTAINS(refusal(unsealed), "no checksum");
}

TEST(CheckpointEnvelope, CheckpointOfAnotherRunIsRefused) {
  EXPECT_CONTAINS(refusal(checkpoint().serialize(), study_run(1)), "another run");
}

TEST(CheckpointEnvelope, CheckpointOfAnotherFormatIsRefused) {
  std::string sealed = checkpoint().serialize();
  const std::uint64_t format = kCheckpointFormat + 1;
  std::memcpy(sealed.data() + 8, &format, sizeof format);
  const std::uint64_t sum = checksum_of(std::string_view(sealed).substr(0, sealed.size() - 8));
  std::memcpy(sealed.data() + sealed.size() - 8, &sum, sizeof sum);
  EXPECT_CONTAINS(refusal(sealed), "format 2");
}

TEST(CheckpointEnvelope, FailsTheRunWhenResumedIntoAnotherRun) {
  RunControl control;
  control.resume_from = checkpoint();
  const RunOutcome outcome = run_simulation(study_run(1), control);
  EXPECT_EQ(outcome.end, RunEnd::failed);
  EXPECT_CONTAINS(outcome.error, "another run");
}

// ---------------------------------------------------------------------------------------------------------
// What a sealed checkpoint restores.

TEST(CheckpointState, ResealedNaNPositionIsRefused) {
  EXPECT_CONTAINS(refusal(resealed(checkpoint(), nan_position)), "x of particle 7 is nan");
}

TEST(CheckpointState, ResealedPairIndexOutOfRangeIsRefused) {
  EXPECT_CONTAINS(refusal(resealed(checkpoint(), pair_index_out_of_range)), "joins particles");
}

TEST(CheckpointState, ParticleOutsideTheBoxIsRefused) {
  Simulation sim = Simulation::restore_state(checkpoint().simulation_state);
  sim.particles().y[3] = -0.25;
  EXPECT_CONTAINS(restore_refusal(sim.save_state()), "particle 3 at");
}

TEST(CheckpointState, MassNotThatOfItsRadiusIsRefused) {
  Simulation sim = Simulation::restore_state(checkpoint().simulation_state);
  sim.particles().radius[5] *= 1.5;
  EXPECT_CONTAINS(restore_refusal(sim.save_state()), "particle 5: its mass");
}

// One particle grown, consistently, past the box: its contact range would span the box and beyond the cell
// arithmetic's bounds.
TEST(CheckpointState, InteractionRangeBeyondTheBoxIsRefused) {
  Simulation sim = Simulation::restore_state(checkpoint().simulation_state);
  const NeighborList& list = sim.neighbors();
  // skin, time since build, largest contact distance and builds are written one after the other.
  const double fields[3] = {list.skin, list.time_since_build, list.max_contact_distance};
  const std::string before(reinterpret_cast<const char*>(fields), sizeof fields);
  Particles& p = sim.particles();
  const double d = 5.0;
  p.radius[0] = d / 2;
  p.mass[0] = std::numbers::pi * d * d * d / 6.0;
  p.inv_mass[0] = 1.0 / p.mass[0];
  p.inv_inertia[0] = 1.0 / (p.mass[0] * d * d / 10.0);
  std::string state = sim.save_state();
  const double grown[3] = {list.skin, list.time_since_build, d};
  const std::size_t at = state.find(before);
  ASSERT_NE(at, std::string::npos);
  ASSERT_EQ(state.find(before, at + 1), std::string::npos);
  state.replace(at, sizeof grown, std::string(reinterpret_cast<const char*>(grown), sizeof grown));
  EXPECT_CONTAINS(restore_refusal(state), "does not fit the box");
}

TEST(CheckpointState, ArrayOfTheWrongLengthIsRefused) {
  Simulation sim = Simulation::restore_state(checkpoint().simulation_state);
  sim.particles().uz.pop_back();
  EXPECT_CONTAINS(restore_refusal(sim.save_state()), "uz has");
}

TEST(CheckpointState, UnsortedPairsAreRefused) {
  const Simulation sim = Simulation::restore_state(checkpoint().simulation_state);
  auto second = sim.neighbors().second;
  ASSERT_GE(second.size(), 2u);
  // Two pairs of one row swapped.
  std::size_t k = 0;
  while (k + 1 < second.size() && sim.neighbors().first[k] != sim.neighbors().first[k + 1]) ++k;
  ASSERT_LT(k + 1, second.size());
  std::swap(second[k], second[k + 1]);
  EXPECT_CONTAINS(restore_refusal(with_array(sim.save_state(), sim.neighbors().second, second)), "out of order");
}

TEST(CheckpointState, ContactFlagOtherThanZeroOrOneIsRefused) {
  const Simulation sim = Simulation::restore_state(checkpoint().simulation_state);
  auto in_contact = sim.neighbors().in_contact;
  ASSERT_FALSE(in_contact.empty());
  in_contact[0] = 7;
  EXPECT_CONTAINS(restore_refusal(with_array(sim.save_state(), sim.neighbors().in_contact, in_contact)),
                  "in_contact flag is 7");
}

// A length that would overflow the reader's size arithmetic is a truncated state, not a huge allocation.
TEST(CheckpointState, HugeArrayLengthIsATruncatedState) {
  const Simulation sim = Simulation::restore_state(checkpoint().simulation_state);
  for (std::uint64_t n : {std::uint64_t{1} << 61, (std::uint64_t{1} << 61) - 1, ~std::uint64_t{0}}) {
    std::string state = sim.save_state();
    std::memcpy(state.data() + offset_of(state, sim.particles().x), &n, sizeof n);
    EXPECT_CONTAINS(restore_refusal(state), "truncated") << n;
  }
}

TEST(CheckpointState, SamplesThatDoNotMatchTheStateAreRefused) {
  RunCheckpoint c = checkpoint();
  c.samples.pop_back();
  EXPECT_CONTAINS(refusal(c.serialize()), "samples do not match");
  c = checkpoint();
  c.samples[2].strain += 1e-9;
  EXPECT_CONTAINS(refusal(c.serialize()), "sample 2 is at strain");
}

// ---------------------------------------------------------------------------------------------------------
// Findings of the fuzz targets (tests/fuzz, docs/reliability.md): each shows its undefined behaviour only in
// the sanitized build (-DSHEARSTUDY_SANITIZE=ON), where it would end the test process.

// A finite but enormous velocity passes validation; the first step throws the particle far beyond the box,
// where the wrap cannot bring it back, and the neighbour list's cell index of that coordinate overflowed int.
TEST(CheckpointFuzzFindings, HugeFiniteVelocityFailsTheResumedRunAsUnstable) {
  const std::string stored = resealed(checkpoint(), [](const Simulation& sim) {
    Simulation changed = sim;
    changed.particles().uz[0] = 1e300;
    return changed.save_state();
  });
  RunControl control;
  control.resume_from = open_checkpoint(stored, study_run(0));
  const RunOutcome outcome = run_simulation(study_run(0), control);
  EXPECT_EQ(outcome.end, RunEnd::failed);
  EXPECT_CONTAINS(outcome.error, "unstable");
}

// ---------------------------------------------------------------------------------------------------------
// Through the real binary: an interrupted study, damaged and rerun.

using testing_support::dump;
using testing_support::ProcessResult;
using testing_support::same_rows;
using testing_support::stored_results;

// The binary with `args` in `cwd`; stdout and stderr in files beside `cwd`. Ended by SIGALRM after 5 minutes.
ProcessResult run_binary(const std::vector<std::string>& args, const fs::path& cwd) {
  return testing_support::run_binary(args, cwd, {.alarm_s = 300});
}

// One connection to a results database, for reading and rewriting checkpoints.
class Database {
 public:
  explicit Database(const fs::path& path) {
    if (sqlite3_open_v2(path.c_str(), &db_, SQLITE_OPEN_READWRITE, nullptr) != SQLITE_OK)
      throw std::runtime_error("cannot open " + path.string());
  }
  ~Database() { sqlite3_close(db_); }
  Database(const Database&) = delete;
  Database& operator=(const Database&) = delete;

  std::string checkpoint_of(std::int64_t run_id) {
    sqlite3_stmt* statement = prepare(fmt::format("select state from checkpoints where run_id = {}", run_id));
    std::string state;
    if (sqlite3_step(statement) == SQLITE_ROW)
      state.assign(static_cast<const char*>(sqlite3_column_blob(statement, 0)),
                   static_cast<std::size_t>(sqlite3_column_bytes(statement, 0)));
    sqlite3_finalize(statement);
    if (state.empty()) throw std::runtime_error(fmt::format("run {} has no checkpoint", run_id));
    return state;
  }

  void set_checkpoint(std::int64_t run_id, const std::string& state) {
    sqlite3_stmt* statement = prepare("update checkpoints set state = ? where run_id = ?");
    sqlite3_bind_blob(statement, 1, state.data(), static_cast<int>(state.size()), SQLITE_TRANSIENT);
    sqlite3_bind_int64(statement, 2, run_id);
    const int rc = sqlite3_step(statement);
    sqlite3_finalize(statement);
    if (rc != SQLITE_DONE || sqlite3_changes(db_) != 1) throw std::runtime_error("cannot rewrite the checkpoint");
  }

 private:
  sqlite3_stmt* prepare(const std::string& sql) {
    sqlite3_stmt* statement = nullptr;
    if (sqlite3_prepare_v2(db_, sql.c_str(), -1, &statement, nullptr) != SQLITE_OK)
      throw std::runtime_error(std::string(sqlite3_errmsg(db_)) + " in " + sql);
    return statement;
  }
  sqlite3* db_ = nullptr;
};

// The study, its uninterrupted results (by the binary), and the same study stopped with both runs at strain 1
// or beyond, each with its checkpoint: made once per test process.
struct Interrupted {
  testing_support::TemporaryDirectory root{"integrity"};
  fs::path study = root / "integrity.json", reference_db = root / "reference" / "results.sqlite";
  fs::path interrupted_db = root / "interrupted.sqlite";
  std::vector<std::string> reference;
  std::string error;

  Interrupted() {
    std::ofstream(study) << kStudy.dump(2);
    const ProcessResult made = run_binary({"run", study.string(), "--db", "results.sqlite", "--threads", "2"},
                                          root.fresh("reference"));
    if (made.status != 0) {
      error = fmt::format("the uninterrupted study exited with {}: {}", made.status, made.err);
      return;
    }
    reference = stored_results(reference_db);

    // Stopped in-process as a signal would stop it: the flag set by the first run past strain 1.
    std::atomic<bool> stop{false};
    const StudyRunHooks hooks = testing_support::stop_past_strain(stop, 1.0);
    RunCommandOptions options;
    options.study_path = study.string();
    options.db_path = interrupted_db.string();
    options.threads = 2;
    options.quiet = true;
    testing::internal::CaptureStdout();
    const int status = run_study_command(options, hooks);
    testing::internal::GetCapturedStdout();
    const std::size_t checkpointed = dump(interrupted_db, "select run_id from checkpoints c join runs r on r.id = "
                                                          "c.run_id where r.status = 'interrupted' and c.strain > 0")
                                         .size();
    if (status != 130 || checkpointed != 2)
      error = "the study did not stop with both runs interrupted and checkpointed";
  }
};

const Interrupted& interrupted() {
  static const Interrupted instance;
  return instance;
}

// The label a run's lines carry: the study varies C alone.
std::string label_of(std::int64_t run_id) {
  const std::vector<std::string> spec =
      dump(interrupted().interrupted_db, fmt::format("select spec from runs where id = {}", run_id));
  return "C=" + json::parse(spec.at(0)).at("C").dump();
}

// Copies the interrupted study, lets `damage` rewrite its checkpoints, reruns it with the binary, and checks
// that it ends with the uninterrupted results and that each run in `warned` (and no other) was restarted with a
// warning naming it and containing `reason`.
void expect_rerun_recovers(const std::string& name, const std::function<void(Database&)>& damage,
                           const std::vector<std::int64_t>& warned, const std::string& reason) {
  ASSERT_EQ(interrupted().error, "");
  const fs::path dir = interrupted().root / name;
  fs::create_directories(dir);
  const fs::path db_path = dir / "results.sqlite";
  fs::copy_file(interrupted().interrupted_db, db_path);
  {
    Database db(db_path);
    damage(db);
  }
  const ProcessResult rerun =
      run_binary({"run", interrupted().study.string(), "--db", "results.sqlite", "--threads", "2"}, dir);
  EXPECT_EQ(rerun.status, 0) << rerun.out << rerun.err;
  EXPECT_TRUE(same_rows(stored_results(db_path), interrupted().reference))
      << "the results differ from the uninterrupted study's";
  EXPECT_TRUE(dump(db_path, "select run_id from checkpoints").empty());
  std::size_t warnings = 0;
  for (std::size_t at = rerun.err.find("cannot be read"); at != std::string::npos;
       at = rerun.err.find("cannot be read", at + 1))
    ++warnings;
  EXPECT_EQ(warnings, warned.size()) << rerun.err;
  for (std::int64_t run_id : warned) {
    const std::string line = fmt::format("{}: its checkpoint cannot be read (", label_of(run_id));
    const std::size_t at = rerun.err.find(line);
    ASSERT_NE(at, std::string::npos) << rerun.err;
    const std::string rest = rerun.err.substr(at, rerun.err.find('\n', at) - at);
    EXPECT_CONTAINS(rest, reason);
    EXPECT_CONTAINS(rest, "it starts again");
  }
}

TEST(CheckpointRerun, UndamagedCheckpointsResumeWithoutAWarning) {
  expect_rerun_recovers("undamaged", [](Database&) {}, {}, "");
}

TEST(CheckpointRerun, FlippedBytesRestartTheRun) {
  expect_rerun_recovers("flipped", [](Database& db) {
    std::string state = db.checkpoint_of(1);
    for (std::size_t at : {state.size() / 3, state.size() / 2, state.size() - 100}) state[at] = static_cast<char>(~state[at]);
    db.set_checkpoint(1, state);
  }, {1}, "checksum does not match");
}

TEST(CheckpointRerun, TruncatedBlobRestartsTheRun) {
  expect_rerun_recovers("truncated", [](Database& db) {
    const std::string state = db.checkpoint_of(2);
    db.set_checkpoint(2, state.substr(0, state.size() * 2 / 3));
  }, {2}, "truncated");
}

TEST(CheckpointRerun, ThousandOverwrittenBytesRestartTheRun) {
  expect_rerun_recovers("overwritten", [](Database& db) {
    std::string state = db.checkpoint_of(1);
    for (std::size_t k = 0; k < 1000; ++k) state[state.size() / 4 + k] = static_cast<char>((k * 2654435761u) >> 13);
    db.set_checkpoint(1, state);
  }, {1}, "checksum does not match");
}

TEST(CheckpointRerun, CheckpointMovedToAnotherRunRestartsThatRun) {
  expect_rerun_recovers("moved", [](Database& db) { db.set_checkpoint(2, db.checkpoint_of(1)); }, {2},
                        "belongs to another run");
}

TEST(CheckpointRerun, ResealedNaNPositionRestartsTheRun) {
  expect_rerun_recovers("nan", [](Database& db) {
    db.set_checkpoint(1, resealed(RunCheckpoint::deserialize(db.checkpoint_of(1)), nan_position));
  }, {1}, "x of particle 7 is nan");
}

TEST(CheckpointRerun, ResealedPairIndexOutOfRangeRestartsTheRun) {
  expect_rerun_recovers("index", [](Database& db) {
    db.set_checkpoint(2, resealed(RunCheckpoint::deserialize(db.checkpoint_of(2)), pair_index_out_of_range));
  }, {2}, "joins particles");
}

// Checkpoints written before the envelope existed cannot be verified: discarded, and the runs start again.
TEST(CheckpointRerun, UnsealedCheckpointsOfTheFormatBeforeRestartTheirRuns) {
  expect_rerun_recovers("unsealed", [](Database& db) {
    for (std::int64_t run_id : {1, 2})
      db.set_checkpoint(run_id, std::string(unseal_checkpoint(db.checkpoint_of(run_id)).payload));
  }, {1, 2}, "no checksum");
}

}  // namespace
}  // namespace shearstudy
