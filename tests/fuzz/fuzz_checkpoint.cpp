// libFuzzer target: bytes as a checkpoint must never crash, and nothing but the documented errors may leave.
// The first byte chooses what the rest is: 0, a stored blob opened as the runner opens one (open_checkpoint, then
// the run resumed for one sample); 1, a payload sealed in a valid envelope first, so that the fuzzer reaches what
// the checksum guards; 2, a bare Simulation state for restore_state, advanced two steps when its neighbour grid is
// small enough for one input to stay cheap. Seeds: fuzz_checkpoint_seeds (docs/reliability.md).
#include <cstddef>
#include <cstdint>
#include <optional>
#include <string>
#include <string_view>

#include "engine/run/checkpoint.h"
#include "engine/run/run_simulation.h"
#include "tests/fuzz/fuzz_spec.h"

using namespace shearstudy;

namespace {

// What the runner does with an opened checkpoint: resume the run (here for one sample). Never throws.
void resume(const RunSpec& spec, RunCheckpoint checkpoint) {
  const double strain = checkpoint.samples.empty() ? 0.0 : checkpoint.samples.back().strain;
  RunControl control;
  control.fixed_strain = strain + spec.sample_interval_strain;
  control.resume_from = std::move(checkpoint);
  run_simulation(spec, control);
}

void advance(Simulation sim) {
  const double half_range = 0.5 * (sim.neighbors().max_contact_distance + sim.neighbors().skin);
  const LeesEdwardsBox& box = sim.box();
  if ((box.a / half_range) * (box.b / half_range) * (box.c / half_range) > 1e6) return;
  sim.advance_and_sample(2);
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  if (size == 0) return 0;
  static const RunSpec spec = fuzz_run_spec();
  static const std::uint64_t identity = run_identity(spec);
  const std::string_view rest(reinterpret_cast<const char*>(data) + 1, size - 1);
  switch (data[0] % 3) {
    case 0:
    case 1: {
      RunCheckpoint checkpoint;
      try {
        checkpoint = open_checkpoint(data[0] % 3 == 0 ? std::string(rest) : seal_checkpoint(rest, identity), spec);
      } catch (const CheckpointError&) {
        return 0;
      }
      resume(spec, std::move(checkpoint));
      return 0;
    }
    default: {
      std::optional<Simulation> sim;
      try {
        sim.emplace(Simulation::restore_state(std::string(rest)));
      } catch (const std::runtime_error&) {
        return 0;
      }
      advance(std::move(*sim));
      return 0;
    }
  }
}
