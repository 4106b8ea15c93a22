// Sealing and opening stored run checkpoints; see checkpoint.h. The checks run in the order that names the
// likeliest cause first: a blob too short or of another kind, then damage (the checksum), then a blob of another
// format or another run, and last a state that is whole but must not reach the kernel.
#include "engine/run/checkpoint.h"

#include <cmath>
#include <cstring>

#include <fmt/format.h>

#include "engine/run/run_simulation.h"
#include "engine/study/study.h"

namespace shearstudy {

namespace {

constexpr char kEnvelopeMagic[8] = {'S', 'H', 'S', 'T', 'C', 'K', 'P', 'T'};
constexpr std::size_t kHeaderBytes = sizeof kEnvelopeMagic + 3 * sizeof(std::uint64_t);
constexpr std::size_t kEnvelopeBytes = kHeaderBytes + sizeof(std::uint64_t);

void append_u64(std::string& out, std::uint64_t value) {
  out.append(reinterpret_cast<const char*>(&value), sizeof value);
}

std::uint64_t u64_at(std::string_view bytes, std::size_t at) {
  std::uint64_t value;
  std::memcpy(&value, bytes.data() + at, sizeof value);
  return value;
}

}  // namespace

std::uint64_t checksum_of(std::string_view bytes) {
  std::uint64_t hash = 0xcbf29ce484222325ULL;  // the FNV-1a 64-bit offset basis and prime
  for (const char c : bytes) {
    hash ^= static_cast<unsigned char>(c);
    hash *= 0x100000001b3ULL;
  }
  return hash;
}

std::uint64_t run_identity(const RunSpec& spec) { return checksum_of(run_spec_to_json(spec).dump()); }

std::string seal_checkpoint(std::string_view payload, std::uint64_t identity) {
  std::string out;
  out.reserve(kEnvelopeBytes + payload.size());
  out.append(kEnvelopeMagic, sizeof kEnvelopeMagic);
  append_u64(out, kCheckpointFormat);
  append_u64(out, identity);
  append_u64(out, payload.size());
  out.append(payload);
  append_u64(out, checksum_of(out));
  return out;
}

UnsealedCheckpoint unseal_checkpoint(std::string_view stored) {
  // A checkpoint of the format before the envelope starts with its state's size and then the state's magic.
  if (stored.size() >= 16 && stored.substr(8, 8) == "SHSTATE1")
    throw CheckpointError("it carries no checksum: written before checkpoints were sealed, it cannot be verified");
  if (stored.size() < sizeof kEnvelopeMagic ||
      std::memcmp(stored.data(), kEnvelopeMagic, sizeof kEnvelopeMagic) != 0)
    throw CheckpointError("it is not a sealed shearstudy checkpoint");
  if (stored.size() < kEnvelopeBytes)
    throw CheckpointError(fmt::format("it is truncated: {} bytes, shorter than its envelope", stored.size()));
  const std::uint64_t payload_size = u64_at(stored, 24);
  if (payload_size != stored.size() - kEnvelopeBytes)
    throw CheckpointError(fmt::format("it is truncated or extended: {} bytes, where its envelope announces a "
                                      "payload of {} bytes",
                                      stored.size(), payload_size));
  const std::size_t sum_at = stored.size() - sizeof(std::uint64_t);
  if (checksum_of(stored.substr(0, sum_at)) != u64_at(stored, sum_at))
    throw CheckpointError("its checksum does not match: it was damaged after it was written");
  if (const std::uint64_t format = u64_at(stored, 8); format != kCheckpointFormat)
    throw CheckpointError(fmt::format("it has format {}, this shearstudy reads format {}", format, kCheckpointFormat));
  return {u64_at(stored, 16), stored.substr(kHeaderBytes, payload_size)};
}

void check_checkpoint_matches(const RunCheckpoint& checkpoint, const Simulation& sim, const RunSpec& spec) {
  auto fail = [](const std::string& what) { throw CheckpointError("its samples do not match its state: " + what); };
  if (sim.dt() != SceneConstants::of(spec.scene).contact.dt || !(sim.effects() == Effects::of(spec.scene)) ||
      sim.scene().box != spec.scene.box)
    throw CheckpointError("its scene is not that of its run");
  if (!(std::isfinite(checkpoint.packing_seconds) && checkpoint.packing_seconds >= 0 &&
        std::isfinite(checkpoint.shearing_seconds) && checkpoint.shearing_seconds >= 0))
    fail("a wall time is negative or not finite");
  // A checkpoint is taken right after a sample; only a run to a fixed strain has a shorter last interval.
  const auto per_sample = static_cast<std::uint64_t>(steps_per_sample(spec, sim));
  const auto steps = static_cast<std::uint64_t>(sim.steps());
  const std::uint64_t expected = (steps + per_sample - 1) / per_sample;
  const std::vector<Sample>& samples = checkpoint.samples;
  if (samples.size() != expected)
    fail(fmt::format("{} samples for {} steps of {} per sample", samples.size(), steps, per_sample));
  for (std::size_t k = 0; k < samples.size(); ++k) {
    const double strain = k + 1 == samples.size()
                              ? sim.strain()
                              : static_cast<double>((k + 1) * per_sample) * sim.dt() * sim.box().shear_rate;
    if (samples[k].strain != strain)
      fail(fmt::format("sample {} is at strain {}, not {}", k, samples[k].strain, strain));
    for (std::size_t q = 0; q < kQuantityCount; ++q)
      if (!std::isfinite(samples[k].values[q]) && static_cast<Quantity>(q) != Quantity::contact_time_number)
        fail(fmt::format("{} of sample {} is {}", kQuantities[q].name, k, samples[k].values[q]));
  }
}

RunCheckpoint open_checkpoint(std::string_view stored, const RunSpec& spec) {
  try {
    RunCheckpoint checkpoint = RunCheckpoint::deserialize(stored);
    if (checkpoint.run_identity != run_identity(spec))
      throw CheckpointError("it belongs to another run: its run identity is not this run's");
    const Simulation trial = Simulation::restore_state(checkpoint.simulation_state);
    check_checkpoint_matches(checkpoint, trial, spec);
    return checkpoint;
  } catch (const CheckpointError&) {
    throw;
  } catch (const std::exception& error) {
    throw CheckpointError(error.what());
  }
}

}  // namespace shearstudy
