// Kernel throughput in particle-steps per second on one core (items_per_second = particles x steps), measured
// in steady shear: the reference state in boxes of 10, 20 and 40 D, the volume fractions 0.40 to 0.65, and what
// the compile-time effect specialisation saves. The same binary also exports a packing as a LAMMPS data file and
// runs one timed reference simulation with a stress series: bench/compare-lammps.sh drives both. See bench/README.md.
#include <benchmark/benchmark.h>

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <ctime>
#include <fstream>
#include <iostream>
#include <map>
#include <memory>
#include <numbers>
#include <string>
#include <string_view>
#include <tuple>
#include <utility>
#include <vector>

#include <unistd.h>

#include <CLI/CLI.hpp>
#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "sim/packing.h"
#include "sim/simulation.h"

namespace shearstudy {
namespace {

// ---- Scenes and their warmed-up simulations --------------------------------------------------------------

SceneParams reference_scene(double box_side) {
  SceneParams scene;  // C = 0.6, K* = 1e4, e = 0.7, mu = 0.5: the paper's reference state
  scene.box = {box_side, box_side, box_side};
  return scene;
}

std::string scene_key(const SceneParams& s, bool general_kernel) {
  return fmt::format("C={} K={} e={} mu={} box={}x{}x{} w={} ndt={} seed={} general={}", s.volume_fraction,
                     s.kstar, s.restitution, s.friction, s.box[0], s.box[1], s.box[2], s.polydispersity,
                     s.steps_per_contact, s.seed, general_kernel);
}

// A packing depends only on C, the box, the polydispersity and the seed (packing.h), so the scenes that differ
// only in K*, e or mu (the Effects group) share one instead of packing the same box again.
const PackingResult& cached_packing(const SceneParams& scene) {
  static std::map<std::string, PackingResult> packings;
  const std::string key = fmt::format("C={} box={}x{}x{} w={} seed={}", scene.volume_fraction, scene.box[0],
                                      scene.box[1], scene.box[2], scene.polydispersity, scene.seed);
  auto it = packings.find(key);
  if (it == packings.end()) it = packings.emplace(key, build_packing(scene)).first;
  return it->second;
}

// Built once per scene and warmed up by a unit of strain, so every benchmark times steady shear, not the
// start-up from rest. Benchmarks that share a scene share the simulation and simply continue it.
Simulation& steady_simulation(const SceneParams& scene, bool general_kernel) {
  static std::map<std::string, std::unique_ptr<Simulation>> simulations;
  const std::string key = scene_key(scene, general_kernel);
  auto it = simulations.find(key);
  if (it == simulations.end()) {
    auto sim = std::make_unique<Simulation>(scene, cached_packing(scene).particles, 1.0);
    if (general_kernel) sim->use_general_kernel();
    sim->advance(sim->steps_per_unit_strain());
    it = simulations.emplace(key, std::move(sim)).first;
  }
  return *it->second;
}

double process_cpu_seconds() {
  timespec t{};
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &t);
  return static_cast<double>(t.tv_sec) + 1e-9 * static_cast<double>(t.tv_nsec);
}

// Steps per timed chunk: about 2e5 particle-steps (some milliseconds), at least 10 steps.
std::int64_t chunk_steps(std::size_t particles) {
  return std::max<std::int64_t>(10, std::llround(2.0e5 / static_cast<double>(particles)));
}

void time_steady_shear(benchmark::State& state, SceneParams scene, bool general_kernel) {
  Simulation& sim = steady_simulation(scene, general_kernel);
  const std::size_t n = sim.particles().size();
  const std::int64_t chunk = chunk_steps(n);
  const std::int64_t builds_before = sim.neighbors().builds;
  const std::int64_t steps_before = sim.steps();
  // CPU time of this process, as Google Benchmark's own rates: on a shared 2-core machine it is far less
  // disturbed by other work than wall time (the Time column shows wall time too).
  const double start = process_cpu_seconds();
  for (auto _ : state) sim.advance(chunk);
  const double seconds = process_cpu_seconds() - start;
  const auto steps_done = static_cast<double>(sim.steps() - steps_before);
  const double particle_steps = steps_done * static_cast<double>(n);
  state.SetItemsProcessed(static_cast<std::int64_t>(particle_steps));
  state.counters["N"] = static_cast<double>(n);
  state.counters["ns_per_particle_step"] = 1e9 * seconds / particle_steps;
  state.counters["us_per_step"] = 1e6 * seconds / steps_done;
  state.counters["steps_per_list_build"] =
      steps_done / std::max<double>(1.0, static_cast<double>(sim.neighbors().builds - builds_before));
}

// ---- The memory floor of a step -------------------------------------------------------------------------

// One buffer a step streams through: `written` when the step stores into it (read, modified, written back).
struct StreamedBuffer {
  std::vector<std::uint64_t> words;
  bool written = false;
};

// The buffers a reference step touches, sized from the warmed-up simulation of that box. As kept: the 25
// particle arrays (all but radius and the three mass terms are stored every step), row_start, and per listed
// pair first, second, in_contact, the spring and C_n, plus the force loop's scratch per touching pair (pair
// index and branch vector, stored and read back). Lean: only what a frictional kernel cannot do without, one
// position, velocity, spin, force and torque and the radius per particle, the partner per listed pair and a
// spring per touching pair.
std::vector<StreamedBuffer> step_buffers(const Simulation& sim, bool lean) {
  const std::size_t n = sim.particles().size();
  const NeighborList& list = sim.neighbors();
  const std::size_t pairs = list.size();
  std::size_t touching = 0;
  for (std::uint8_t flag : list.in_contact) touching += flag;
  std::vector<StreamedBuffer> buffers;
  auto add = [&](std::size_t elements, std::size_t bytes_each, bool written) {
    buffers.push_back({std::vector<std::uint64_t>((elements * bytes_each + 7) / 8, 1), written});
  };
  if (lean) {
    for (int k = 0; k < 15; ++k) add(n, sizeof(double), true);  // x, u, spin, force, torque
    add(n, sizeof(double), false);                              // radius
    add(pairs, sizeof(std::uint32_t), false);                   // partner
    for (int k = 0; k < 3; ++k) add(touching, sizeof(double), true);  // spring
    return buffers;
  }
  Particles layout = sim.particles();  // a copy: arrays() needs a mutable object
  const std::array<const ParticleArray*, 4> read_only{&layout.radius, &layout.mass, &layout.inv_mass,
                                                      &layout.inv_inertia};
  for (const ParticleArray* a : layout.arrays())
    add(n, sizeof(double), std::find(read_only.begin(), read_only.end(), a) == read_only.end());
  add(n + 1, sizeof(std::uint32_t), false);                                // row_start
  add(pairs, sizeof(std::uint32_t), false);                                // first
  add(pairs, sizeof(std::uint32_t), false);                                // second
  add(pairs, sizeof(std::uint8_t), true);                                  // in_contact
  for (int k = 0; k < 3; ++k) add(pairs, sizeof(double), true);            // tangential spring
  add(pairs, sizeof(double), false);                                       // C_n
  add(touching, sizeof(std::uint32_t), true);                              // scratch: pair
  for (int k = 0; k < 3; ++k) add(touching, sizeof(double), true);         // scratch: branch vector
  return buffers;
}

// Times one sweep per "step" over those buffers, each in its own loop (one stream at a time, the easiest
// pattern for the hardware prefetcher): a lower bound on what moving a step's data costs on this machine, with
// no arithmetic, no gathers and every byte touched once (the real step touches the particle arrays twice).
// Unless a kernel hides its memory traffic behind its arithmetic, the bound's growth from the 10 D to the 40 D
// box adds to its step; measured against the 20% bar in the summary.
void time_memory_floor(benchmark::State& state, SceneParams scene, bool lean) {
  const Simulation& sim = steady_simulation(scene, false);
  std::vector<StreamedBuffer> buffers = step_buffers(sim, lean);
  std::uint64_t key = 0;  // XOR with an opaque zero: the stores keep every value, the compiler cannot drop them
  benchmark::DoNotOptimize(key);
  double bytes = 0.0;
  for (const StreamedBuffer& b : buffers) bytes += 8.0 * static_cast<double>(b.words.size());
  std::uint64_t checksum = 0;
  const double start = process_cpu_seconds();
  for (auto _ : state)
    for (StreamedBuffer& b : buffers) {
      std::uint64_t* w = b.words.data();
      const std::size_t size = b.words.size();
      if (b.written) {
        for (std::size_t k = 0; k < size; ++k) w[k] ^= key;
      } else {
        for (std::size_t k = 0; k < size; ++k) checksum ^= w[k];
      }
      benchmark::ClobberMemory();
    }
  const double seconds = process_cpu_seconds() - start;
  benchmark::DoNotOptimize(checksum);
  const auto sweeps = static_cast<double>(state.iterations());
  const auto n = static_cast<double>(sim.particles().size());
  state.SetItemsProcessed(static_cast<std::int64_t>(sweeps * n));
  state.counters["N"] = n;
  state.counters["ns_per_particle_step"] = 1e9 * seconds / (sweeps * n);
  state.counters["MB_per_step"] = bytes / 1e6;
  state.counters["bytes_per_particle"] = bytes / n;
  state.counters["GB_per_s"] = bytes * sweeps / seconds / 1e9;
}

// ---- Many small boxes at once ------------------------------------------------------------------------------

// The registered name of a Copies benchmark (one step per visit carries no suffix).
std::string copies_name(int copies, int steps) {
  return fmt::format("Copies/box:10/copies:{}{}", copies, steps == 1 ? "" : fmt::format("/steps:{}", steps));
}

// `copies` independent copies of the warmed-up 10 D reference simulation, advanced in turn by `steps` steps each
// (one call of advance). With many copies their combined state (0.5 MB each) leaves the cache, so every visit's
// data come from memory, while each step keeps the 10 D box's geometry: its partners within some 130 particles,
// its list lifetime. Against one copy (advanced the same way), this roughly separates what memory traffic costs
// from what the geometry of a large box adds (bench/README.md, item 8). With steps > 1 a copy's state is fetched
// once for several steps: the most that advancing a box's regions several steps at a time (temporal blocking)
// could save.
void time_copies(benchmark::State& state, int copies, int steps) {
  static std::map<std::pair<int, int>, std::vector<Simulation>> sets;
  std::vector<Simulation>& sims = sets[{copies, steps}];
  if (sims.empty()) {
    const std::string steady = steady_simulation(reference_scene(10.0), false).save_state();
    for (int k = 0; k < copies; ++k) {
      sims.push_back(Simulation::restore_state(steady));
      sims.back().advance(k % 97);  // so that their list builds fall on different steps
    }
  }
  double particles = 0.0;
  for (const Simulation& sim : sims) particles += static_cast<double>(sim.particles().size());
  const double start = process_cpu_seconds();
  for (auto _ : state)
    for (Simulation& sim : sims) sim.advance(steps);
  const double seconds = process_cpu_seconds() - start;
  const double particle_steps = static_cast<double>(state.iterations()) * particles * steps;
  state.SetItemsProcessed(static_cast<std::int64_t>(particle_steps));
  state.counters["N"] = particles;
  state.counters["ns_per_particle_step"] = 1e9 * seconds / particle_steps;
}

// ---- The benchmark list ----------------------------------------------------------------------------------

void register_benchmarks() {
  // Each timed window spans at least 400 steps (at about 100 ns per particle-step): the list of a 72k box lasts
  // 40-80 steps and one build costs about as much as five steps, so a window of 0.5 s (some 45 steps at 40 D)
  // read 10-20% more or less depending on whether a build fell into it.
  auto add = [](const std::string& name, SceneParams scene, bool general_kernel = false) {
    const double particles =
        scene.volume_fraction * scene.box[0] * scene.box[1] * scene.box[2] / (std::numbers::pi / 6.0);
    benchmark::RegisterBenchmark(name.c_str(), time_steady_shear, scene, general_kernel)
        ->Unit(benchmark::kMillisecond)
        ->MinTime(std::max(0.5, 400.0 * particles * 100e-9));
  };
  // The reference state against system size: the cost per particle-step should not grow with N.
  for (double side : {10.0, 20.0, 40.0}) add(fmt::format("Reference/box:{}", side), reference_scene(side));
  // Whether the cost follows the number of particles or the extent of the cell order's layers (x-z planes, the
  // reach of the partners j > i): boxes of the same N with the layers of the 20 D and the 40 D box.
  for (const auto& [x, y, z] :
       {std::tuple{20.0, 160.0, 20.0}, std::tuple{40.0, 10.0, 40.0}, std::tuple{20.0, 40.0, 20.0}}) {
    SceneParams scene = reference_scene(x);
    scene.box = {x, y, z};
    add(fmt::format("Shape/box:{}x{}x{}", x, y, z), scene);
  }
  // The 10 D box's geometry with a large box's memory traffic (see time_copies).
  // With several steps per visit of a copy (1 and 64 copies only): what fetching the state once for k steps
  // would recover.
  for (const auto& [copies, steps] : {std::pair{1, 1}, std::pair{8, 1}, std::pair{64, 1}, std::pair{256, 1},
                                      std::pair{1, 2}, std::pair{64, 2}, std::pair{1, 4}, std::pair{64, 4}})
    benchmark::RegisterBenchmark(copies_name(copies, steps).c_str(), time_copies, copies, steps)
        ->Unit(benchmark::kMillisecond)
        ->MinTime(1.0);
  // What merely streaming each box's state once per step costs (see time_memory_floor).
  for (bool lean : {false, true})
    for (double side : {10.0, 20.0, 40.0})
      benchmark::RegisterBenchmark(fmt::format("MemoryFloor/{}/box:{}", lean ? "lean" : "kept", side).c_str(),
                                   time_memory_floor, reference_scene(side), lean)
          ->Unit(benchmark::kMillisecond);
  for (double c : {0.40, 0.60, 0.65}) {
    SceneParams scene = reference_scene(10.0);
    scene.volume_fraction = c;
    add(fmt::format("VolumeFraction/C:{:.2f}", c), scene);
  }
  // What the compile-time specialisation saves: each effect off, and the general kernel forced on a scene
  // that needs neither (the same trajectory to round-off, at the general kernel's cost). A mu = 0, e = 1 scene
  // dissipates nothing and heats up under shear; it still times the kernel it runs.
  for (double mu : {0.5, 0.0})
    for (double e : {0.7, 1.0}) {
      SceneParams scene = reference_scene(10.0);
      scene.friction = mu;
      scene.restitution = e;
      add(fmt::format("Effects/mu:{}/e:{}", mu, e), scene);
    }
  SceneParams plain = reference_scene(10.0);
  plain.friction = 0.0;
  plain.restitution = 1.0;
  add("Effects/general_kernel/mu:0/e:1", plain, true);
  // The frictionless kernel carries a leaner state (no spins, torques, springs or contact flags: about 300 bytes
  // per particle against 491): how its cost grows from the 10 D to the 40 D box (bench/README.md, item 8).
  SceneParams frictionless = reference_scene(40.0);
  frictionless.friction = 0.0;
  add("Effects/mu:0/e:0.7/box:40", frictionless);
}

// Prints the usual console table, then the two figures of merit the table leaves to arithmetic: how flat the
// cost per particle-step stays against N, and what each effect's specialisation saves.
class SummaryReporter : public benchmark::ConsoleReporter {
 public:
  explicit SummaryReporter(bool color) : ConsoleReporter(color ? OO_ColorTabular : OO_Tabular) {}

  void ReportRuns(const std::vector<Run>& runs) override {
    ConsoleReporter::ReportRuns(runs);
    for (const Run& run : runs) {
      if (run.error_occurred || run.run_type != Run::RT_Iteration) continue;
      const auto it = run.counters.find("ns_per_particle_step");
      // The registered name, without the suffixes Google Benchmark appends (repetitions, time type).
      if (it != run.counters.end()) costs_[run.run_name.function_name].push_back(it->second.value);
    }
  }

  void Finalize() override {
    ConsoleReporter::Finalize();
    std::ostream& out = GetOutputStream();
    // With --benchmark_repetitions, the median of the repetitions: on a shared host single repetitions move by
    // 10-20%, and interleaved ones (--benchmark_enable_random_interleaving) see the same drift.
    auto cost = [&](const std::string& name) {
      const auto it = costs_.find(name);
      if (it == costs_.end()) return std::nan("");
      std::vector<double> v = it->second;
      std::sort(v.begin(), v.end());
      const std::size_t m = v.size() / 2;
      return v.size() % 2 ? v[m] : 0.5 * (v[m - 1] + v[m]);
    };
    std::size_t repetitions = 0;
    for (const auto& [name, values] : costs_) repetitions = std::max(repetitions, values.size());
    out << "\nSummary (ns per particle-step on one core; lower is faster"
        << (repetitions > 1 ? fmt::format("; medians of {} repetitions", repetitions) : std::string()) << ")\n";
    double lo = INFINITY, hi = 0.0;
    for (const char* side : {"10", "20", "40"}) {
      const double c = cost(fmt::format("Reference/box:{}", side));
      if (std::isnan(c)) continue;
      out << fmt::format("  reference state, {:>2} D box: {:7.1f} ns  ({:.3g} particle-steps/s)\n", side, c,
                         1e9 / c);
      lo = std::min(lo, c);
      hi = std::max(hi, c);
    }
    if (hi > 0.0 && lo < hi)
      out << fmt::format("  cost spread over box sizes: {:.0f}% (max / min - 1; the bar is 20%)\n",
                         100.0 * (hi / lo - 1.0));
    // How much of the bar's allowance one streaming sweep of the state takes (bench/README.md, item 8).
    const double step_10 = cost("Reference/box:10");
    for (const char* layout : {"kept", "lean"}) {
      const double floor_10 = cost(fmt::format("MemoryFloor/{}/box:10", layout));
      const double floor_40 = cost(fmt::format("MemoryFloor/{}/box:40", layout));
      if (std::isnan(floor_10) || std::isnan(floor_40)) continue;
      out << fmt::format("  memory floor, {} buffers: {:.1f} ns at 10 D, {:.1f} ns at 40 D", layout, floor_10,
                         floor_40);
      if (!std::isnan(step_10))
        out << fmt::format(" (growth {:.0f}% of the 10 D step)", 100.0 * (floor_40 - floor_10) / step_10);
      out << "\n";
    }
    const double one_copy = cost(copies_name(1, 1)), many_copies = cost(copies_name(256, 1));
    if (!std::isnan(one_copy) && !std::isnan(many_copies))
      out << fmt::format("  10 D box with its state in memory: 256 copies {:.1f} ns against one copy {:.1f} ns, "
                         "{:+.0f}%\n",
                         many_copies, one_copy, 100.0 * (many_copies / one_copy - 1.0));
    // The same state fetched once per visit of a copy for 1, 2 or 4 steps (temporal blocking's ceiling).
    for (int steps : {1, 2, 4}) {
      const double one = cost(copies_name(1, steps)), many = cost(copies_name(64, steps));
      if (std::isnan(one) || std::isnan(many)) continue;
      out << fmt::format("  64 copies against one, {} step{} per visit: {:.1f} ns against {:.1f} ns, {:.2f}x\n",
                         steps, steps == 1 ? "" : "s", many, one, many / one);
    }
    auto saving = [&](const std::string& label, const std::string& special, const std::string& general) {
      const double s = cost(special), g = cost(general);
      if (std::isnan(s) || std::isnan(g)) return;
      out << fmt::format("  {}: {:.1f} ns against {:.1f} ns, {:.2f}x\n", label, s, g, g / s);
    };
    saving("mu = 0 scene against mu = 0.5 (e = 0.7)", "Effects/mu:0/e:0.7", "Effects/mu:0.5/e:0.7");
    saving("e = 1 scene against e = 0.7 (mu = 0.5)", "Effects/mu:0.5/e:1", "Effects/mu:0.5/e:0.7");
    saving("mu = 0, e = 1: specialised against general kernel, same scene", "Effects/mu:0/e:1",
           "Effects/general_kernel/mu:0/e:1");
    saving("mu = 0 scene (e = 0.7), 10 D against 40 D box", "Effects/mu:0/e:0.7", "Effects/mu:0/e:0.7/box:40");
  }

 private:
  std::map<std::string, std::vector<double>> costs_;  // ns per particle-step of each repetition
};

// ---- Modes for bench/compare-lammps.sh -------------------------------------------------------------------

struct SceneOptions {
  double box = 10.0, volume_fraction = 0.6, kstar = 1e4, restitution = 0.7, friction = 0.5, polydispersity = 0.2;
  int steps_per_contact = 50;
  std::uint64_t seed = 1;

  void add_to(CLI::App& app) {
    app.add_option("--box", box, "cubic box side in mean diameters");
    app.add_option("--C", volume_fraction, "volume fraction");
    app.add_option("--kstar", kstar, "K*");
    app.add_option("--e", restitution, "restitution");
    app.add_option("--mu", friction, "friction coefficient");
    app.add_option("--polydispersity", polydispersity, "width of the diameter distribution");
    app.add_option("--n-dt", steps_per_contact, "time steps per contact time");
    app.add_option("--seed", seed, "packing seed");
  }
  SceneParams scene() const {
    SceneParams s;
    s.box = {box, box, box};
    s.volume_fraction = volume_fraction;
    s.kstar = kstar;
    s.restitution = restitution;
    s.friction = friction;
    s.polydispersity = polydispersity;
    s.steps_per_contact = steps_per_contact;
    s.seed = seed;
    return s;
  }
};

// The contact-law constants in LAMMPS's pair gran/hooke/history terms, and the time step: what a LAMMPS input
// needs to run the same scene. LAMMPS's damping force is m_eff gamma_n v_n with one gamma_n for every pair,
// ours C_n v_n with C_n = 2 zeta sqrt(m_eff K_n) per pair, so gamma_n is matched for two mean-size particles.
nlohmann::json lammps_constants(const SceneParams& scene) {
  const SceneConstants k = SceneConstants::of(scene);
  const double mean_pair_mass = std::numbers::pi / 12.0;  // m_eff of two D = 1 spheres of density 1
  auto pair_restitution = [&](double d) {  // e of a pair of two spheres of diameter d under LAMMPS's damping
    const double m_eff = std::numbers::pi * d * d * d / 12.0;
    const double omega0 = std::sqrt(k.contact.kn / m_eff);
    const double zeta = 2.0 * k.contact.zeta * std::sqrt(k.contact.kn / mean_pair_mass) / (2.0 * omega0);
    return zeta < 1.0 ? std::exp(-std::numbers::pi * zeta / std::sqrt(1.0 - zeta * zeta)) : 0.0;
  };
  const double d_lo = 1.0 - 0.5 * scene.polydispersity, d_hi = 1.0 + 0.5 * scene.polydispersity;
  return {{"dt", k.contact.dt},
          {"kn", k.contact.kn},
          {"kt", k.contact.ks},
          {"xmu", k.contact.friction},
          {"zeta", k.contact.zeta},
          {"gamma_n", 2.0 * k.contact.zeta * std::sqrt(k.contact.kn / mean_pair_mass)},
          {"restitution_smallest_pair", pair_restitution(d_lo)},
          {"restitution_largest_pair", pair_restitution(d_hi)},
          {"contact_time", k.mean_pair_contact_time}};
}

// Writes the packed initial configuration of a scene as a LAMMPS data file (atom_style sphere: id type diameter
// density x y z), triclinic with zero tilt so that fix deform can shear it, and with the lab-frame velocities of
// a particle at rest in the mean flow (u_x = gammadot y), which is where a shearstudy run starts.
int export_lammps(const SceneOptions& options, const std::string& path) {
  const SceneParams scene = options.scene();
  const PackingResult packed = build_packing(scene);
  const Particles& p = packed.particles;
  LeesEdwardsBox box{scene.box[0], scene.box[1], scene.box[2], 1.0, 0.0};
  std::ofstream out(path);
  if (!out) {
    std::cerr << "cannot write " << path << "\n";
    return 1;
  }
  out << fmt::format("LAMMPS data file from shearstudy_bench: C = {}, box {} D, polydispersity {}, seed {}\n\n",
                     scene.volume_fraction, scene.box[0], scene.polydispersity, scene.seed);
  out << fmt::format("{} atoms\n1 atom types\n\n", p.size());
  out << fmt::format("0 {:.17g} xlo xhi\n0 {:.17g} ylo yhi\n0 {:.17g} zlo zhi\n0 0 0 xy xz yz\n\n", box.a, box.b,
                     box.c);
  out << "Atoms # sphere\n\n";
  std::vector<double> y(p.size());
  for (std::size_t i = 0; i < p.size(); ++i) {
    double xi = p.x[i], yi = p.y[i], zi = p.z[i];
    box.wrap(xi, yi, zi);
    y[i] = yi;
    out << fmt::format("{} 1 {:.17g} 1 {:.17g} {:.17g} {:.17g}\n", i + 1, 2.0 * p.radius[i], xi, yi, zi);
  }
  out << "\nVelocities\n\n";
  for (std::size_t i = 0; i < p.size(); ++i)
    out << fmt::format("{} {:.17g} {:.17g} {:.17g} 0 0 0\n", i + 1, box.shear_rate * y[i] + p.ux[i], p.uy[i],
                       p.uz[i]);
  nlohmann::json info = lammps_constants(scene);
  info["N"] = p.size();
  info["box"] = scene.box;
  info["max_overlap"] = packed.report.max_overlap;
  info["steps_per_unit_strain"] = std::llround(1.0 / info["dt"].get<double>());
  std::cout << info.dump() << "\n";
  return 0;
}

// Packs a scene and shears it to a strain, sampling sigma_xy*, sigma_yy* and T* every few steps into a series
// file; prints one JSON object with N, steps and the wall time split into packing and shearing.
int run_reference(const SceneOptions& options, double strain, double sample_strain, double skin,
                  const std::string& series_path) {
  const SceneParams scene = options.scene();
  const auto start = std::chrono::steady_clock::now();
  const PackingResult packed = build_packing(scene);
  Simulation sim(scene, packed.particles, 1.0);
  if (skin > 0.0) sim.set_neighbor_skin(skin);
  const double packing_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  const std::int64_t sample_every = std::max<std::int64_t>(1, std::llround(sample_strain / sim.dt()));
  const std::int64_t total = std::llround(strain / sim.dt());
  std::vector<Sample> samples;
  samples.reserve(static_cast<std::size_t>(total / sample_every + 1));
  const auto shear_start = std::chrono::steady_clock::now();
  const double shear_cpu_start = process_cpu_seconds();
  for (std::int64_t done = 0; done < total; done += sample_every)
    samples.push_back(sim.advance_and_sample(std::min(sample_every, total - done)));
  const double shearing_seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - shear_start).count();
  const double shearing_cpu_seconds = process_cpu_seconds() - shear_cpu_start;
  if (!series_path.empty()) {
    std::ofstream out(series_path);
    out << "# strain sigma_xy sigma_yx sigma_yy T_t T_r T coordination\n";
    using Q = Quantity;
    for (const Sample& s : samples)
      out << fmt::format("{:.6f} {:.8g} {:.8g} {:.8g} {:.8g} {:.8g} {:.8g} {:.6g}\n", s.strain, s[Q::sigma_xy],
                         s[Q::sigma_yx], s[Q::sigma_yy], s[Q::T_t], s[Q::T_r], s[Q::T], s[Q::coordination]);
  }
  const double n = static_cast<double>(sim.particles().size());
  const nlohmann::json result = {
      {"N", sim.particles().size()},
      {"steps", sim.steps()},
      {"strain", sim.strain()},
      {"dt", sim.dt()},
      {"sample_every", sample_every},
      {"skin", sim.neighbors().skin},
      {"neighbor_builds", sim.neighbors().builds},
      {"wall_s", {{"packing", packing_seconds}, {"shearing", shearing_seconds}}},
      {"cpu_s", {{"shearing", shearing_cpu_seconds}}},
      {"particle_steps_per_s", n * static_cast<double>(sim.steps()) / shearing_seconds},
      {"particle_steps_per_cpu_s", n * static_cast<double>(sim.steps()) / shearing_cpu_seconds}};
  std::cout << result.dump() << "\n";
  return 0;
}

// The modes above, when asked for; otherwise -1 and the arguments are Google Benchmark's.
int run_mode(int argc, char** argv) {
  bool wants_mode = false;
  for (int i = 1; i < argc; ++i) {
    const std::string_view arg = argv[i];
    if (arg.starts_with("--export-lammps") || arg == "--run-reference") wants_mode = true;
  }
  if (!wants_mode) return -1;
  CLI::App app{"shearstudy_bench modes for bench/compare-lammps.sh"};
  SceneOptions options;
  options.add_to(app);
  std::string export_path, series_path;
  bool run = false;
  double strain = 5.0, sample_strain = 0.01, skin = 0.0;
  app.add_option("--export-lammps", export_path, "write the packed scene as a LAMMPS data file and exit");
  app.add_flag("--run-reference", run, "shear the scene to --strain and print its timing as JSON");
  app.add_option("--strain", strain, "strain to shear to (--run-reference)");
  app.add_option("--sample-strain", sample_strain, "strain between samples (--run-reference)");
  app.add_option("--skin", skin, "neighbour-list skin in D (default: the kernel's own)");
  app.add_option("--series", series_path, "file for the sampled series (--run-reference)");
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e) == 0 ? 0 : 2;
  }
  try {
    if (!export_path.empty()) return export_lammps(options, export_path);
    return run_reference(options, strain, sample_strain, skin, series_path);
  } catch (const std::exception& e) {
    std::cerr << "shearstudy_bench: " << e.what() << "\n";
    return 1;
  }
}

}  // namespace
}  // namespace shearstudy

int main(int argc, char** argv) {
  if (const int status = shearstudy::run_mode(argc, argv); status >= 0) return status;
  // The summary needs the console table; with another format the default reporter is used (read the flag
  // before Initialize strips it).
  bool console = true, color = isatty(STDOUT_FILENO) != 0;
  for (int i = 1; i < argc; ++i) {
    const std::string_view arg = argv[i];
    if (arg.starts_with("--benchmark_format") && arg != "--benchmark_format=console") console = false;
    if (arg == "--benchmark_color=false" || arg == "--benchmark_color=no") color = false;
  }
  shearstudy::register_benchmarks();
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
  if (console) {
    shearstudy::SummaryReporter reporter(color);
    benchmark::RunSpecifiedBenchmarks(&reporter);
  } else {
    benchmark::RunSpecifiedBenchmarks();
  }
  benchmark::Shutdown();
  return 0;
}
