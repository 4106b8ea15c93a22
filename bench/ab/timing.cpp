// One kernel version's timing entry point for bench/ab-kernels.sh. Compiled once per version, with the namespace
// renamed (-Dshearstudy=shearstudy_a) and AB_TIME named (time_a), so two versions of sim/ live in one process.
#include <ctime>
#include <functional>
#include <string>

#include "sim/simulation.h"

namespace {
double cpu_seconds() {
  timespec t{};
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &t);
  return static_cast<double>(t.tv_sec) + 1e-9 * static_cast<double>(t.tv_nsec);
}
}  // namespace

// Restores a checkpoint, rebuilds its list (so the particles are in this version's order), advances 20 steps
// untimed, then `steps` timed: CPU ns per particle-step. `final_state` gets a hash of the checkpoint after the
// run, which tells whether two versions followed the same trajectory bit for bit.
double AB_TIME(const std::string& state, long steps, std::size_t& final_state) {
  shearstudy::Simulation sim = shearstudy::Simulation::restore_state(state);
  sim.set_neighbor_skin(sim.neighbors().skin);
  sim.advance(20);
  const double start = cpu_seconds();
  sim.advance(steps);
  const double seconds = cpu_seconds() - start;
  final_state = std::hash<std::string>{}(sim.save_state());
  return 1e9 * seconds / (static_cast<double>(steps) * static_cast<double>(sim.particles().size()));
}

// The warmed-up reference state (C = 0.6, K* = 1e4, e = 0.7, mu = 0.5) in a cubic box of `side` D, one unit of
// strain past the packing, as a checkpoint.
std::string AB_STATE(double side) {
  shearstudy::SceneParams scene;
  scene.box = {side, side, side};
  shearstudy::Simulation sim(scene);
  sim.advance(sim.steps_per_unit_strain());
  return sim.save_state();
}
