// One run to steady state; see run_simulation.h. The sampling and checking schedule depends only on the sample
// count, never on wall time, so a resumed run takes exactly the samples an uninterrupted one would.
#include "engine/run/run_simulation.h"

#include <chrono>
#include <cmath>
#include <cstring>
#include <stdexcept>

#include <fmt/format.h>

#include "engine/run/checkpoint.h"
#include "engine/run/clock.h"
#include "sim/packing.h"

namespace shearstudy {

namespace {

using Clock = std::chrono::steady_clock;

template <class T>
void append(std::string& out, const T& value) {
  out.append(reinterpret_cast<const char*>(&value), sizeof(T));
}

// The next value of `in` at `at`, for a payload whose checksum held: a short one is a writer's bug.
template <class T>
T take(std::string_view in, std::size_t& at) {
  if (sizeof(T) > in.size() - at) throw std::runtime_error("run checkpoint is truncated");
  T value;
  std::memcpy(&value, in.data() + at, sizeof(T));
  at += sizeof(T);
  return value;
}

// The first non-finite quantity of a sample, if any. The contact time number is NaN by design when it is not
// measured or no contact ended in the interval.
std::optional<std::string_view> non_finite_quantity(const Sample& s) {
  for (std::size_t q = 0; q < kQuantityCount; ++q)
    if (!std::isfinite(s.values[q]) && static_cast<Quantity>(q) != Quantity::contact_time_number)
      return kQuantities[q].name;
  return std::nullopt;
}

}  // namespace

std::string RunCheckpoint::serialize() const {
  std::string out;
  append(out, std::uint64_t{simulation_state.size()});
  out += simulation_state;
  append(out, std::uint64_t{samples.size()});
  out.append(reinterpret_cast<const char*>(samples.data()), samples.size() * sizeof(Sample));
  append(out, packing_seconds);
  append(out, shearing_seconds);
  return seal_checkpoint(out, run_identity);
}

RunCheckpoint RunCheckpoint::deserialize(std::string_view sealed) {
  const UnsealedCheckpoint unsealed = unseal_checkpoint(sealed);
  const std::string_view bytes = unsealed.payload;
  RunCheckpoint c;
  c.run_identity = unsealed.identity;
  std::size_t at = 0;
  const auto state_size = take<std::uint64_t>(bytes, at);
  if (state_size > bytes.size() - at) throw std::runtime_error("run checkpoint is truncated");
  c.simulation_state = bytes.substr(at, state_size);
  at += state_size;
  const auto sample_count = take<std::uint64_t>(bytes, at);
  if (sample_count > (bytes.size() - at) / sizeof(Sample)) throw std::runtime_error("run checkpoint is truncated");
  c.samples.resize(sample_count);
  if (sample_count > 0) std::memcpy(c.samples.data(), bytes.data() + at, sample_count * sizeof(Sample));
  at += sample_count * sizeof(Sample);
  c.packing_seconds = take<double>(bytes, at);
  c.shearing_seconds = take<double>(bytes, at);
  if (at != bytes.size()) throw std::runtime_error("run checkpoint has trailing bytes");
  return c;
}

double ledger_open_fraction(const Sample& s, const EnergyLedger& ledger) {
  const double remainder = s[Quantity::E] - ledger.initial_energy - (ledger.work_input - ledger.dissipated());
  const double scale = std::max({std::abs(ledger.work_input), ledger.dissipated(), std::abs(s[Quantity::E]),
                                 std::abs(ledger.initial_energy)});
  return scale > 0.0 ? std::abs(remainder) / scale : 0.0;
}


std::int64_t steps_per_sample(const RunSpec& spec, const Simulation& sim) {
  return std::max<std::int64_t>(1, std::llround(spec.sample_interval_strain / (sim.dt() * sim.box().shear_rate)));
}

RunOutcome run_simulation(const RunSpec& spec, const RunControl& control) {
  RunOutcome out;
  try {
    std::optional<Simulation> sim;
    const std::uint64_t identity = control.resume_from || control.on_checkpoint ? run_identity(spec) : 0;
    if (control.resume_from) {
      if (control.resume_from->run_identity != identity)
        throw CheckpointError("the checkpoint to resume from belongs to another run");
      sim.emplace(Simulation::restore_state(control.resume_from->simulation_state));
      check_checkpoint_matches(*control.resume_from, *sim, spec);
      out.samples = control.resume_from->samples;
      out.packing_seconds = control.resume_from->packing_seconds;
      out.shearing_seconds = control.resume_from->shearing_seconds;
    } else {
      const auto start = Clock::now();
      try {
        sim.emplace(spec.scene);
      } catch (const PackingError& error) {
        out.end = RunEnd::failed;
        out.error = fmt::format("packing failed: {}", error.what());
        out.packing_seconds = seconds_since(start);
        return out;
      }
      out.packing_seconds = seconds_since(start);
    }
    out.particles = sim->particles().size();
    out.packing = sim->packing();

    const std::int64_t per_sample = steps_per_sample(spec, *sim);
    const double strain_per_sample = static_cast<double>(per_sample) * sim->dt() * sim->box().shear_rate;
    const double target_strain = control.fixed_strain.value_or(spec.steady.max_strain);
    const std::int64_t target_steps = std::llround(target_strain / (sim->dt() * sim->box().shear_rate));
    const auto samples_per_check = static_cast<std::size_t>(
        std::max<long long>(1, std::llround(spec.steady.check_interval_strain / strain_per_sample)));

    auto checkpoint = [&] {
      RunCheckpoint c;
      c.simulation_state = sim->save_state();
      c.samples = out.samples;
      c.packing_seconds = out.packing_seconds;
      c.shearing_seconds = out.shearing_seconds;
      c.run_identity = identity;
      return c;
    };

    bool converged = false;
    auto chunk_start = Clock::now();
    auto last_checkpoint = Clock::now();
    while (sim->steps() < target_steps && !converged) {
      // The last sample of a fixed-strain run may be closer than a whole interval: the run ends exactly there.
      const Sample s = sim->advance_and_sample(std::min(per_sample, target_steps - sim->steps()));
      if (const auto bad = non_finite_quantity(s)) {
        out.end = RunEnd::failed;
        out.error = fmt::format("unstable: {} became {} at step {} (strain {:.4g})", *bad, s[*quantity_from_name(*bad)],
                                sim->steps(), sim->strain());
        out.samples.push_back(s);
        out.steps = sim->steps();
        out.strain = sim->strain();
        out.shearing_seconds += seconds_since(chunk_start);
        return out;
      }
      if (const double open = ledger_open_fraction(s, sim->ledger()); open > kUnstableLedgerFraction) {
        out.end = RunEnd::failed;
        out.error = fmt::format("unstable: the energy ledger is open by {:.3g} of the energy handled at step {} "
                                "(strain {:.4g}; a healthy run stays below {:g}): the time step is too large for "
                                "this scene, raise n_dt",
                                open, sim->steps(), sim->strain(), kHealthyLedgerFraction);
        out.samples.push_back(s);
        out.steps = sim->steps();
        out.strain = sim->strain();
        out.ledger = sim->ledger();
        out.shearing_seconds += seconds_since(chunk_start);
        return out;
      }
      out.samples.push_back(s);
      if (!control.fixed_strain && out.samples.size() % samples_per_check == 0) {
        const SteadyStateAssessment a = assess_steady_state(out.samples, spec.steady);
        converged = a.converged;
        if (control.on_progress) control.on_progress(sim->strain(), a);
        if (control.on_samples) control.on_samples(out.samples);
      }
      const bool stop = control.stop_requested && control.stop_requested->load();
      if (stop || (control.on_checkpoint && seconds_since(last_checkpoint) >= spec.checkpoint_interval_s)) {
        out.shearing_seconds += seconds_since(chunk_start);
        chunk_start = Clock::now();
        if (control.on_checkpoint) control.on_checkpoint(checkpoint());
        last_checkpoint = Clock::now();
        if (stop && !converged && sim->steps() < target_steps) {
          out.end = RunEnd::interrupted;
          out.steps = sim->steps();
          out.strain = sim->strain();
          return out;
        }
      }
    }
    out.shearing_seconds += seconds_since(chunk_start);
    out.steps = sim->steps();
    out.strain = sim->strain();
    out.ledger = sim->ledger();
    out.assessment = assess_steady_state(out.samples, spec.steady);
    out.end = control.fixed_strain ? RunEnd::fixed_strain : (converged ? RunEnd::converged : RunEnd::max_strain);
    out.energy_balance =
        energy_balance(std::span<const Sample>(out.samples).subspan(std::min(out.assessment.cut, out.samples.size())));
  } catch (const std::exception& error) {
    out.end = RunEnd::failed;
    out.error = error.what();
  }
  return out;
}

}  // namespace shearstudy
