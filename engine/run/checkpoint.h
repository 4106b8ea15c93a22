// A run's checkpoint and the envelope it is stored in: a format version, the identity of its run and a checksum
// over both and the payload, so that a damaged, foreign or unverifiable checkpoint is recognised, and what it
// restores is validated, before the kernel sees it. The runner then starts the run again from its packing,
// which gives the results of an uninterrupted run.
#pragma once

#include <cstdint>
#include <stdexcept>
#include <string>
#include <string_view>
#include <vector>

#include "engine/study/run_spec.h"
#include "sim/quantities.h"
#include "sim/simulation.h"

namespace shearstudy {

// Why a checkpoint cannot be used, in one line that reads after "its checkpoint cannot be read (...)".
struct CheckpointError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

// Bumped whenever the simulation's state list (Simulation::state_fields) or the quantities of a sample change.
inline constexpr std::uint64_t kCheckpointFormat = 2;

// The state of a run in progress, enough to continue it bitwise: the simulation and its samples.
struct RunCheckpoint {
  std::string simulation_state;  // Simulation::save_state()
  std::vector<Sample> samples;
  double packing_seconds = 0.0;
  double shearing_seconds = 0.0;
  std::uint64_t run_identity = 0;  // run_identity(spec) of the run it belongs to
  // The fields in a sealed envelope, and back: deserialize throws CheckpointError for a blob that is damaged,
  // truncated, unsealed or of another format; open_checkpoint() checks the rest.
  std::string serialize() const;
  static RunCheckpoint deserialize(std::string_view bytes);
};

// FNV-1a, 64 bits: a single changed byte always changes it, any other damage goes unnoticed with probability
// about 2^-64.
std::uint64_t checksum_of(std::string_view bytes);

// Which run a checkpoint belongs to: the checksum of the run's canonical spec JSON (run_spec_to_json), the
// same text by which the results store knows the run.
std::uint64_t run_identity(const RunSpec& spec);

// Layout: "SHSTCKPT", u64 format, u64 run identity, u64 payload size, the payload, u64 checksum of all before it.
std::string seal_checkpoint(std::string_view payload, std::uint64_t identity);

struct UnsealedCheckpoint {
  std::uint64_t identity = 0;
  std::string_view payload;  // a view into the stored bytes
};
// Verifies the envelope (length, checksum, format); throws CheckpointError.
UnsealedCheckpoint unseal_checkpoint(std::string_view stored);

// Throws CheckpointError unless the checkpoint's samples and scene are those of `spec`'s run at the state `sim`
// restored from it: one sample every steps_per_sample steps up to the state's step, each at its strain, every
// measured value finite.
void check_checkpoint_matches(const RunCheckpoint& checkpoint, const Simulation& sim, const RunSpec& spec);

// A stored checkpoint of `spec`'s run, verified: its envelope, its run, a trial restore of its state (see
// Simulation::restore_state) and check_checkpoint_matches. Throws CheckpointError with the reason.
RunCheckpoint open_checkpoint(std::string_view stored, const RunSpec& spec);

}  // namespace shearstudy
