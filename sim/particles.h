// The particles as a structure of arrays: the DEM loops stream through these.
// Units are the kernel's (D = rho = gammadot = 1). Velocities are peculiar: u' = u - gammadot y x_hat.
// Each array starts at its own cache line within a 4 KiB page (sim/staggered_array.h): the kick-and-drift pass
// touches 24 of them at one index, and at equal page offsets they would all fall into one L1 set.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <vector>

#include "sim/staggered_array.h"

namespace shearstudy {

// One per-particle array of doubles. The particle arrays take the even staggers, 2 k cache lines for the k-th
// array of Particles::arrays(), so that all 25 start in distinct L1 sets; the neighbour list's per-pair arrays
// take odd ones.
using ParticleArray = StaggeredVector<double>;
inline ParticleArray particle_array(unsigned k) { return staggered<double>(2 * k); }

struct Particles {
  // Centre, inside [0, a) x [0, b) x [0, c).
  ParticleArray x = particle_array(0), y = particle_array(1), z = particle_array(2);
  // Peculiar velocity u'.
  ParticleArray ux = particle_array(3), uy = particle_array(4), uz = particle_array(5);
  // Spin (absolute angular velocity); unused when mu = 0.
  ParticleArray wx = particle_array(6), wy = particle_array(7), wz = particle_array(8);
  // Total contact force.
  ParticleArray fx = particle_array(9), fy = particle_array(10), fz = particle_array(11);
  // Total contact torque about the centre; unused when mu = 0.
  ParticleArray tx = particle_array(12), ty = particle_array(13), tz = particle_array(14);
  // Solid spheres: I = m d^2 / 10.
  ParticleArray radius = particle_array(15), mass = particle_array(16), inv_mass = particle_array(17),
                inv_inertia = particle_array(18);
  // The peculiar velocity predicted at the force time (u at the half step plus half a kick with the old force):
  // the dashpot needs the velocity at the same time as the overlap, to second order.
  ParticleArray predicted_ux = particle_array(19), predicted_uy = particle_array(20),
                predicted_uz = particle_array(21);
  // Peculiar displacement since the neighbour list was built: decides when it must be rebuilt.
  ParticleArray drift_x = particle_array(22), drift_y = particle_array(23), drift_z = particle_array(24);
  // Identity of each particle: the arrays are reordered along the cells at neighbour-list builds, for cache
  // locality, and id[i] is the index the particle had when the scene was built.
  // (A plain vector: only list builds touch it.)
  std::vector<std::uint32_t> id;

  std::size_t size() const { return x.size(); }

  void resize(std::size_t n) {
    for (auto* v : arrays()) v->assign(n, 0.0);
    id.resize(n);
    for (std::size_t i = 0; i < n; ++i) id[i] = static_cast<std::uint32_t>(i);
  }

  // Reorders every particle: new index k holds what index order[k] held. The arrays hand their buffers on
  // through one scratch buffer whose stagger none of them uses, so they keep distinct staggers without a copy.
  void permute(const std::vector<std::uint32_t>& order) {
    const std::size_t n = order.size();
    bool used[kStaggerSlots] = {};
    for (ParticleArray* v : arrays()) used[stagger_of(v->data())] = true;
    unsigned spare = 0;
    while (spare + 2 < kStaggerSlots && used[spare]) spare += 2;  // 25 arrays, 32 even staggers: one is free
    ParticleArray scratch = staggered<double>(spare);
    scratch.resize(n);
    for (ParticleArray* v : arrays()) {
      for (std::size_t k = 0; k < n; ++k) scratch[k] = (*v)[order[k]];
      v->swap(scratch);
    }
    std::vector<std::uint32_t> ids(n);
    for (std::size_t k = 0; k < n; ++k) ids[k] = id[order[k]];
    id.swap(ids);
  }

  // Every array, in a fixed order: for checkpoints and reordering; array_names in the same order.
  static constexpr std::array<const char*, 25> array_names{
      "x", "y", "z", "ux", "uy", "uz", "wx", "wy", "wz", "fx", "fy", "fz", "tx", "ty", "tz", "radius", "mass",
      "inv_mass", "inv_inertia", "predicted_ux", "predicted_uy", "predicted_uz", "drift_x", "drift_y", "drift_z"};
  std::array<ParticleArray*, 25> arrays() {
    return std::array<ParticleArray*, 25>{&x, &y, &z, &ux, &uy, &uz, &wx, &wy, &wz, &fx, &fy, &fz, &tx, &ty, &tz,
                                          &radius, &mass, &inv_mass, &inv_inertia, &predicted_ux, &predicted_uy,
                                          &predicted_uz, &drift_x, &drift_y, &drift_z};
  }
};

}  // namespace shearstudy
