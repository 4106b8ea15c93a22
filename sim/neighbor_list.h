// Verlet list of candidate contact pairs, built from a cell list that sees the Lees-Edwards images, and the
// per-pair contact history (the tangential and rolling springs) carried across rebuilds.
// A pair (i, j), i < j, is listed while |r_ij| < r_i + r_j + skin. The list stays valid while no unlisted pair
// can have come into contact: the two largest peculiar displacements plus the affine stretch of a pair,
// gammadot * t * (largest contact distance + skin), stays below the skin. Lab-frame displacement is not the test:
// the mean shear flow moves particles far without bringing any pair much closer.
#pragma once

#include <algorithm>
#include <cstdint>
#include <stdexcept>
#include <vector>

#include "sim/lees_edwards.h"
#include "sim/particles.h"
#include "sim/staggered_array.h"

namespace shearstudy {

// A per-pair array. The pair arrays take the odd staggers (2 k + 1 cache lines), apart from the particle arrays'
// even ones: the force loop touches up to eight of them at one index.
template <class T>
StaggeredVector<T> pair_array(unsigned k) {
  return staggered<T>(2 * k + 1);
}

struct NeighborList {
  double skin = 0.3;  // in mean diameters
  bool reorder_particles = true;  // sort the particle arrays along the cells at every build (cache locality)
  // Pairs sorted by (first, second), first < second.
  StaggeredVector<std::uint32_t> first = pair_array<std::uint32_t>(0), second = pair_array<std::uint32_t>(1);
  // Tangential spring x_s of each pair (zero when the pair is not in contact); kept only when mu > 0.
  StaggeredVector<double> tangential_spring_x = pair_array<double>(2), tangential_spring_y = pair_array<double>(3),
                          tangential_spring_z = pair_array<double>(4);
  // Rolling spring xi_r of each pair (zero when the pair is not in contact); kept only when mu_r > 0.
  StaggeredVector<double> rolling_spring_x = pair_array<double>(10), rolling_spring_y = pair_array<double>(11),
                          rolling_spring_z = pair_array<double>(15);
  // Whether each pair was in contact at the last force evaluation: a pair entering contact starts its spring
  // at zero. Kept when mu > 0, mu_r > 0 or contact durations are measured.
  StaggeredVector<std::uint8_t> in_contact = pair_array<std::uint8_t>(5);
  // When each pair's current contact began (simulation time); kept only when contact durations are measured.
  StaggeredVector<double> contact_start = pair_array<double>(6);
  // Dashpot coefficient C_n of each pair, 2 zeta sqrt(m_eff K_n); kept only when e < 1.
  StaggeredVector<double> damping = pair_array<double>(7);
  // Where each particle's pairs start: the pairs of first particle i are row_start[i] .. row_start[i + 1]
  // (derived from first, so never saved). The force loop walks the list by rows and loads particle i once.
  StaggeredVector<std::uint32_t> row_start = pair_array<std::uint32_t>(8);
  // Scratch of the force loop, sized at build so the loop never allocates: the pairs in contact this step (the
  // top bit set when the pair has just come into contact) and their branch vectors.
  StaggeredVector<std::uint32_t> touching_pair = pair_array<std::uint32_t>(9);
  StaggeredVector<double> touching_rx = pair_array<double>(12), touching_ry = pair_array<double>(13),
                          touching_rz = pair_array<double>(14);
  // How far the partners j of a row i reach ahead in the particle order, max (j - i), over the pairs that do not
  // wrap around the box (j - i <= N / 2; the few that do reach the far end). The force loop prefetches there.
  // Derived from the list, so never saved.
  std::size_t partner_reach = 0;
  bool always_prefetch = false;  // prefetch in the force loop whatever the box's size (for tests)
  double time_since_build = 0.0;  // gammadot * (time since build) is the strain the affine stretch is bounded by
  double max_contact_distance = 0.0;  // 2 * largest radius
  std::int64_t builds = 0;

  std::size_t size() const { return first.size(); }
  // Derives row_start from first and sizes the force loop's scratch arrays to the pair list, for particles
  // 0 .. particles - 1 (after a build or a restore).
  void size_scratch(std::size_t particles) {
    for (auto* v : {&touching_rx, &touching_ry, &touching_rz}) v->resize(first.size());
    // The force loop keeps a flag in the top bit of a pair's index.
    if (first.size() >= (std::size_t{1} << 31)) throw std::length_error("neighbour list too long");
    touching_pair.resize(first.size());
    row_start.assign(particles + 1, 0);
    for (std::uint32_t i : first) ++row_start[i + 1];
    for (std::size_t i = 0; i < particles; ++i) row_start[i + 1] += row_start[i];
    partner_reach = 0;
    for (std::size_t k = 0; k < first.size(); ++k) {
      const std::size_t ahead = second[k] - first[k];
      if (ahead <= particles / 2) partner_reach = std::max(partner_reach, ahead);
    }
  }

  // True when the list may miss a contact: see the header comment.
  // pair_displacement_bound: the sum of the two largest |drift| since the build, which bounds how much the
  // peculiar motion of any pair can have changed its separation.
  bool needs_rebuild(double pair_displacement_bound, const LeesEdwardsBox& box) const {
    const double affine_stretch = box.shear_rate * time_since_build * (max_contact_distance + skin);
    return pair_displacement_bound + affine_stretch >= skin;
  }

  // Rebuilds the pair list from positions; keeps the springs of every pair listed before and after.
  // With reorder_particles the particle arrays are permuted into cell order first (ids follow).
  // With keep_damping, the contact law's C_n = 2 zeta sqrt(m_eff kn) is stored for every pair. Resets the drift of
  // every particle.
  void build(Particles& particles, const LeesEdwardsBox& box, bool keep_tangential_history, bool keep_damping,
             double kn, double zeta, bool keep_contact_start = false, bool keep_rolling_history = false);
};

}  // namespace shearstudy
