// The force loop over the Verlet list: prefetch, gather, the contact law of sim/contact_law.h for each touching
// pair, scatter. The loop is one template; the effects a scene uses are compile-time flags of the law
// (LinearContact), so a mu = 0 scene carries no tangential history and no spins, an e = 1 scene no dashpot, and a
// mu_r = 0 scene no rolling spring. Signs and equations: sim/contact_law.h.
#pragma once

#include <cmath>
#include <cstdint>
#include <initializer_list>
#include <tuple>
#include <utility>

#include "sim/contact_law.h"
#include "sim/lees_edwards.h"
#include "sim/neighbor_list.h"
#include "sim/particles.h"

namespace shearstudy {

// What one force evaluation adds up. The ledger terms are summed every step; the rest only when sampling.
struct ContactSums {
  // Ledger, every step.
  double power_contact = 0.0;           // -sum r_ij,y f_ij,x: contact part of V * W / gammadot
  double collision_dissipation_rate = 0.0;  // sum C_n xdot_n^2 at the force time
  double friction_dissipation = 0.0;    // sum mu F_n^e |slip| over this step (an energy, not a rate)
  double rolling_dissipation = 0.0;     // sum mu_r F_n^e |rolling slip| over this step (an energy)
  // Sampling only.
  double stress[3][3] = {};             // sum r_a f_b over contacts (the virial, not yet divided by V)
  double normal_elastic_energy = 0.0;   // sum K_n x_n^2 / 2
  double tangential_elastic_energy = 0.0;  // sum K_s x_s^2 / 2
  double rolling_elastic_energy = 0.0;  // sum K_r xi_r^2 / 2
  std::int64_t contacts = 0;
  std::int64_t sliding_contacts = 0;
  // Contact durations, when measured: contacts that ended at this evaluation and their summed durations.
  std::int64_t ended_contacts = 0;
  double ended_contact_time = 0.0;
};

constexpr std::size_t kContactBlock = 128;  // contacts evaluated together in the force loop's pass 2

// Prefetching in the force loop. In a box too large for the cache, a particle's data come from main memory when
// it first becomes the partner j of a row i, the row NeighborList::partner_reach before its own. Those first
// touches form a dozen short streams, one per row of cells ahead, which the hardware prefetcher does not follow;
// so each pass asks for the particle a little past that reach, one cache line (8 particles) at a time, in every
// array it gathers from or scatters into, and for the springs and dashpot constants (read by pair for the
// touching pairs only) a block ahead. Below kPrefetchFromBytes everything stays in the cache and the prefetches
// would only cost instructions. The figures: bench/README.md, "Measured figures", item 7.
constexpr std::size_t kPrefetchBeyondReach = 16;      // particles past the reach
constexpr std::size_t kParticlesPerLine = 8;          // doubles per 64-byte line
constexpr std::size_t kPrefetchFromBytes = 8u << 20;  // of particle arrays plus pair arrays
constexpr std::size_t kParticleBytes =
    std::tuple_size_v<decltype(std::declval<Particles&>().arrays())> * sizeof(double);
constexpr std::size_t kPairBytes = 2 * sizeof(std::uint32_t) + 4 * sizeof(double) + 1;  // pair, spring, C_n, flag

inline void prefetch_lines(std::initializer_list<const double*> arrays, std::size_t index) {
  for (const double* a : arrays) __builtin_prefetch(a + index);
}

// Computes the contact forces (and torques with friction) for every listed pair into p.fx.. (and p.tx..),
// which must be zero on entry. Tangential springs are advanced with the half-step velocities in p.ux.. and
// p.wx.. (their displacement over the step is exactly v_{n+1/2} dt in velocity Verlet); the dashpot uses the
// predicted velocities p.predicted_u*.
template <class Model, bool Sample>
ContactSums compute_contact_forces(Particles& p, NeighborList& list, const LeesEdwardsBox& box,
                                   const ContactConstants& k, double now = 0.0) {
  ContactSums sums;
  const std::uint32_t* second = list.second.data();
  const double* x = p.x.data();
  const double* y = p.y.data();
  const double* z = p.z.data();
  const double* radius = p.radius.data();
  double* fx = p.fx.data();
  double* fy = p.fy.data();
  double* fz = p.fz.data();
  const double gd = box.shear_rate;
  const double* predicted_ux = p.predicted_ux.data();
  const double* predicted_uy = p.predicted_uy.data();
  const double* predicted_uz = p.predicted_uz.data();
  const double* ux = p.ux.data();
  const double* uy = p.uy.data();
  const double* uz = p.uz.data();
  const double* wx = p.wx.data();
  const double* wy = p.wy.data();
  const double* wz = p.wz.data();
  double* tx = p.tx.data();
  double* ty = p.ty.data();
  double* tz = p.tz.data();
  double* spring_x = list.tangential_spring_x.data();
  double* spring_y = list.tangential_spring_y.data();
  double* spring_z = list.tangential_spring_z.data();
  double* rolling_x = list.rolling_spring_x.data();
  double* rolling_y = list.rolling_spring_y.data();
  double* rolling_z = list.rolling_spring_z.data();
  const double* pair_damping = list.damping.data();

  // Pass 1 over every listed pair: branch vector (minimum image across the sheared images) and whether the
  // pair touches, compacted without a branch into the scratch arrays. Roughly half the listed pairs touch, so a
  // branch here would be mispredicted often. Every listed pair pays this pass's stores, so it stores only what
  // pass 2 cannot cheaply find again: the pair (with its "fresh" flag in the top bit) and the branch vector;
  // pass 2 reads the two particles from the list itself.
  // Raw pointers, hoisted: the byte stores below may alias anything, so members would be reloaded each pair.
  const std::uint32_t* first = list.first.data();
  std::uint32_t* touching_pair = list.touching_pair.data();
  double* touching_rx = list.touching_rx.data();
  double* touching_ry = list.touching_ry.data();
  double* touching_rz = list.touching_rz.data();
  std::uint8_t* in_contact = list.in_contact.data();
  const std::uint32_t* row_start = list.row_start.data();
  const std::size_t rows = list.row_start.empty() ? 0 : list.row_start.size() - 1;
  const LeesEdwardsBox image = box;
  std::size_t touching = 0;
  const std::size_t reach = list.partner_reach + kPrefetchBeyondReach;
  const bool prefetch =
      list.always_prefetch || p.size() * kParticleBytes + list.size() * kPairBytes > kPrefetchFromBytes;
  // By rows of the list (pairs sorted by first): particle i is loaded once for all its pairs.
  for (std::size_t row = 0; row < rows; ++row) {
    const auto i = static_cast<std::uint32_t>(row);
    if (prefetch && row % kParticlesPerLine == 0 && row + reach < rows)
      prefetch_lines({x, y, z, radius}, row + reach);
    const double xi = x[i], yi = y[i], zi = z[i], ri = radius[i];
    const std::uint32_t row_end = row_start[row + 1];
    for (std::uint32_t pair = row_start[row]; pair < row_end; ++pair) {
      const std::uint32_t j = second[pair];
      double rx = xi - x[j], ry = yi - y[j], rz = zi - z[j];
      image.minimum_image_in_box(rx, ry, rz);
      const double r2 = rx * rx + ry * ry + rz * rz;
      const double contact_distance = ri + radius[j];
      const bool is_touching = r2 < contact_distance * contact_distance;
      std::uint32_t entry = pair;
      if constexpr (Model::needs_contact_flags) {
        const bool was_touching = in_contact[pair];
        entry |= static_cast<std::uint32_t>(!was_touching) << 31;
        in_contact[pair] = is_touching;
        if constexpr (Model::needs_contact_time) {
          // A contact's duration runs from the first evaluation that sees it touch to the first that does not.
          if (is_touching && !was_touching) list.contact_start[pair] = now;
          if (!is_touching && was_touching) {
            ++sums.ended_contacts;
            sums.ended_contact_time += now - list.contact_start[pair];
          }
        }
      }
      touching_pair[touching] = entry;
      touching_rx[touching] = rx;
      touching_ry[touching] = ry;
      touching_rz[touching] = rz;
      touching += is_touching;
    }
  }

  // Pass 2 over the touching pairs, in blocks: gather each contact's inputs into contiguous arrays, evaluate the
  // contact law in a loop without indirect access (the compiler vectorises it: square roots and divisions four
  // at a time with AVX2, eight with AVX-512), then scatter forces and torques and add up the sums in contact
  // order (deterministic).
  constexpr std::size_t kBlock = kContactBlock;
  constexpr std::uint32_t kPairMask = 0x7fffffffu;  // below the "fresh" bit (size_scratch caps the list)
  constexpr bool kHistory = Model::needs_tangential_history || Model::needs_rolling_history;
  std::size_t prefetched = reach;   // particles below this (from the reach on) were asked for
  std::size_t prefetched_pair = 0;  // pairs below this were asked for
  for (std::size_t block = 0; block < touching; block += kBlock) {
    const std::size_t count = std::min(kBlock, touching - block);
    if (prefetch) {
      // Ask for what the coming rows' partners and the next block's springs need (see kPrefetchBeyondReach).
      const std::size_t last_row = first[touching_pair[block + count - 1] & kPairMask];
      for (; prefetched < std::min(rows, last_row + reach); prefetched += kParticlesPerLine) {
        prefetch_lines({radius, fx, fy, fz}, prefetched);
        if constexpr (Model::needs_dashpot) prefetch_lines({predicted_ux, predicted_uy, predicted_uz}, prefetched);
        if constexpr (Model::needs_tangential_history)
          prefetch_lines({ux, uy, uz, wx, wy, wz, tx, ty, tz}, prefetched);
        else if constexpr (Model::needs_spin)
          prefetch_lines({wx, wy, wz, tx, ty, tz}, prefetched);
      }
      if constexpr (kHistory || Model::needs_dashpot) {
        const std::size_t last_pair = touching_pair[std::min(block + count + kBlock, touching) - 1] & kPairMask;
        for (; prefetched_pair < last_pair; prefetched_pair += kParticlesPerLine) {
          if constexpr (Model::needs_tangential_history)
            prefetch_lines({spring_x, spring_y, spring_z}, prefetched_pair);
          if constexpr (Model::needs_rolling_history)
            prefetch_lines({rolling_x, rolling_y, rolling_z}, prefetched_pair);
          if constexpr (Model::needs_dashpot) prefetch_lines({pair_damping}, prefetched_pair);
        }
      }
    }
    const double* block_rx = touching_rx + block;
    const double* block_ry = touching_ry + block;
    const double* block_rz = touching_rz + block;
    // Inputs.
    std::uint32_t pair_of[kBlock], particle_i[kBlock], particle_j[kBlock];
    double radius_i[kBlock], radius_j[kBlock];
    double closing_x[kBlock], closing_y[kBlock], closing_z[kBlock], damping[kBlock];  // dashpot
    double relative_x[kBlock], relative_y[kBlock], relative_z[kBlock];               // friction
    double spin_x[kBlock], spin_y[kBlock], spin_z[kBlock];
    double spring_in_x[kBlock], spring_in_y[kBlock], spring_in_z[kBlock];
    double relative_spin_x[kBlock], relative_spin_y[kBlock], relative_spin_z[kBlock];  // rolling
    double rolling_in_x[kBlock], rolling_in_y[kBlock], rolling_in_z[kBlock];
    // Outputs.
    double force_x[kBlock], force_y[kBlock], force_z[kBlock];
    double torque_x[kBlock], torque_y[kBlock], torque_z[kBlock];  // per unit lever arm
    double spring_out_x[kBlock], spring_out_y[kBlock], spring_out_z[kBlock];
    double collision_rate[kBlock], slip_work[kBlock], sliding[kBlock];
    double normal_energy[kBlock], tangential_energy[kBlock];
    double rolling_torque_x[kBlock], rolling_torque_y[kBlock], rolling_torque_z[kBlock];
    double rolling_out_x[kBlock], rolling_out_y[kBlock], rolling_out_z[kBlock];
    double rolling_work[kBlock], rolling_energy[kBlock];

    // The gather, in loops of few streams each: one loop over all of them runs out of registers and reloads its
    // base pointers from the stack at every contact.
    for (std::size_t b = 0; b < count; ++b) {
      const std::uint32_t pair = touching_pair[block + b] & kPairMask;
      pair_of[b] = pair;
      particle_i[b] = first[pair];
      particle_j[b] = second[pair];
    }
    for (std::size_t b = 0; b < count; ++b) {
      radius_i[b] = radius[particle_i[b]];
      radius_j[b] = radius[particle_j[b]];
    }
    if constexpr (Model::needs_dashpot) {
      // Relative velocity at the force time, lab frame: the mean flow adds gammadot r_y along x.
      for (std::size_t b = 0; b < count; ++b) {
        const std::uint32_t i = particle_i[b], j = particle_j[b];
        closing_x[b] = predicted_ux[i] - predicted_ux[j] + gd * block_ry[b];
        closing_y[b] = predicted_uy[i] - predicted_uy[j];
        closing_z[b] = predicted_uz[i] - predicted_uz[j];
      }
      for (std::size_t b = 0; b < count; ++b) damping[b] = pair_damping[pair_of[b]];
    }
    if constexpr (Model::needs_tangential_history) {
      // Half-step velocities: the spring's increment is then exactly the step's tangential displacement.
      for (std::size_t b = 0; b < count; ++b) {
        const std::uint32_t i = particle_i[b], j = particle_j[b];
        relative_x[b] = ux[i] - ux[j] + gd * block_ry[b];
        relative_y[b] = uy[i] - uy[j];
        relative_z[b] = uz[i] - uz[j];
      }
      for (std::size_t b = 0; b < count; ++b) {
        const std::uint32_t i = particle_i[b], j = particle_j[b];
        spin_x[b] = radius_i[b] * wx[i] + radius_j[b] * wx[j];
        spin_y[b] = radius_i[b] * wy[i] + radius_j[b] * wy[j];
        spin_z[b] = radius_i[b] * wz[i] + radius_j[b] * wz[j];
      }
      for (std::size_t b = 0; b < count; ++b) {
        // Loaded unconditionally, then selected: a conditional load keeps this loop from vectorising.
        const std::uint32_t pair = pair_of[b];
        const bool fresh = touching_pair[block + b] >> 31;
        const double stored_x = spring_x[pair], stored_y = spring_y[pair], stored_z = spring_z[pair];
        spring_in_x[b] = fresh ? 0.0 : stored_x;
        spring_in_y[b] = fresh ? 0.0 : stored_y;
        spring_in_z[b] = fresh ? 0.0 : stored_z;
      }
    }
    if constexpr (Model::needs_rolling_history) {
      // Half-step spins, as for the tangential spring.
      for (std::size_t b = 0; b < count; ++b) {
        const std::uint32_t i = particle_i[b], j = particle_j[b];
        relative_spin_x[b] = wx[i] - wx[j];
        relative_spin_y[b] = wy[i] - wy[j];
        relative_spin_z[b] = wz[i] - wz[j];
      }
      for (std::size_t b = 0; b < count; ++b) {
        const std::uint32_t pair = pair_of[b];
        const bool fresh = touching_pair[block + b] >> 31;
        const double stored_x = rolling_x[pair], stored_y = rolling_y[pair], stored_z = rolling_z[pair];
        rolling_in_x[b] = fresh ? 0.0 : stored_x;
        rolling_in_y[b] = fresh ? 0.0 : stored_y;
        rolling_in_z[b] = fresh ? 0.0 : stored_z;
      }
    }

    // The law, one contact at a time from the gathered arrays (its structs live in registers once inlined).
    for (std::size_t b = 0; b < count; ++b) {
      ContactInput c;
      c.rx = block_rx[b];
      c.ry = block_ry[b];
      c.rz = block_rz[b];
      c.radius_i = radius_i[b];
      c.radius_j = radius_j[b];
      if constexpr (Model::needs_dashpot) {
        c.closing_x = closing_x[b];
        c.closing_y = closing_y[b];
        c.closing_z = closing_z[b];
        c.damping = damping[b];
      }
      if constexpr (Model::needs_tangential_history) {
        c.relative_x = relative_x[b];
        c.relative_y = relative_y[b];
        c.relative_z = relative_z[b];
        c.spin_x = spin_x[b];
        c.spin_y = spin_y[b];
        c.spin_z = spin_z[b];
        c.spring_x = spring_in_x[b];
        c.spring_y = spring_in_y[b];
        c.spring_z = spring_in_z[b];
      }
      if constexpr (Model::needs_rolling_history) {
        c.relative_spin_x = relative_spin_x[b];
        c.relative_spin_y = relative_spin_y[b];
        c.relative_spin_z = relative_spin_z[b];
        c.rolling_x = rolling_in_x[b];
        c.rolling_y = rolling_in_y[b];
        c.rolling_z = rolling_in_z[b];
      }
      ContactOutput o;
      Model::template evaluate<Sample>(k, c, o);
      force_x[b] = o.fx;
      force_y[b] = o.fy;
      force_z[b] = o.fz;
      if constexpr (Model::needs_dashpot) collision_rate[b] = o.collision_rate;
      if constexpr (Model::needs_tangential_history) {
        torque_x[b] = o.torque_x;
        torque_y[b] = o.torque_y;
        torque_z[b] = o.torque_z;
        spring_out_x[b] = o.spring_x;
        spring_out_y[b] = o.spring_y;
        spring_out_z[b] = o.spring_z;
        slip_work[b] = o.slip_work;
        sliding[b] = o.sliding;
        if constexpr (Sample) tangential_energy[b] = o.tangential_energy;
      }
      if constexpr (Model::needs_rolling_history) {
        rolling_torque_x[b] = o.rolling_torque_x;
        rolling_torque_y[b] = o.rolling_torque_y;
        rolling_torque_z[b] = o.rolling_torque_z;
        rolling_out_x[b] = o.rolling_x;
        rolling_out_y[b] = o.rolling_y;
        rolling_out_z[b] = o.rolling_z;
        rolling_work[b] = o.rolling_slip_work;
        if constexpr (Sample) rolling_energy[b] = o.rolling_energy;
      }
      if constexpr (Sample) normal_energy[b] = o.normal_energy;
    }

    // Scatter. Contacts come sorted by i, so i's share is summed in registers until i changes: no chain of
    // stores and reloads through fx[i].
    std::uint32_t current = first[touching_pair[block] & kPairMask];
    double sum_fx = 0.0, sum_fy = 0.0, sum_fz = 0.0, sum_tx = 0.0, sum_ty = 0.0, sum_tz = 0.0;
    auto flush = [&] {
      fx[current] += sum_fx;
      fy[current] += sum_fy;
      fz[current] += sum_fz;
      sum_fx = sum_fy = sum_fz = 0.0;
      if constexpr (Model::needs_spin) {
        tx[current] += sum_tx;
        ty[current] += sum_ty;
        tz[current] += sum_tz;
        sum_tx = sum_ty = sum_tz = 0.0;
      }
    };
    for (std::size_t b = 0; b < count; ++b) {
      const std::uint32_t pair = pair_of[b];
      const std::uint32_t i = particle_i[b], j = particle_j[b];
      if (i != current) {
        flush();
        current = i;
      }
      sum_fx += force_x[b];
      sum_fy += force_y[b];
      sum_fz += force_z[b];
      fx[j] -= force_x[b];
      fy[j] -= force_y[b];
      fz[j] -= force_z[b];
      sums.power_contact -= block_ry[b] * force_x[b];
      if constexpr (Model::needs_dashpot) sums.collision_dissipation_rate += collision_rate[b];
      if constexpr (Model::needs_tangential_history) {
        sum_tx += radius_i[b] * torque_x[b];
        sum_ty += radius_i[b] * torque_y[b];
        sum_tz += radius_i[b] * torque_z[b];
        tx[j] += radius_j[b] * torque_x[b];
        ty[j] += radius_j[b] * torque_y[b];
        tz[j] += radius_j[b] * torque_z[b];
        spring_x[pair] = spring_out_x[b];
        spring_y[pair] = spring_out_y[b];
        spring_z[pair] = spring_out_z[b];
        sums.friction_dissipation += slip_work[b];
      }
      if constexpr (Model::needs_rolling_history) {
        // A couple: +M_r on i, -M_r on j.
        sum_tx += rolling_torque_x[b];
        sum_ty += rolling_torque_y[b];
        sum_tz += rolling_torque_z[b];
        tx[j] -= rolling_torque_x[b];
        ty[j] -= rolling_torque_y[b];
        tz[j] -= rolling_torque_z[b];
        rolling_x[pair] = rolling_out_x[b];
        rolling_y[pair] = rolling_out_y[b];
        rolling_z[pair] = rolling_out_z[b];
        sums.rolling_dissipation += rolling_work[b];
      }
      if constexpr (Sample) {
        const double r[3] = {block_rx[b], block_ry[b], block_rz[b]};
        const double f[3] = {force_x[b], force_y[b], force_z[b]};
        for (int a = 0; a < 3; ++a)
          for (int c = 0; c < 3; ++c) sums.stress[a][c] += r[a] * f[c];
        sums.normal_elastic_energy += normal_energy[b];
        if constexpr (Model::needs_tangential_history) {
          sums.tangential_elastic_energy += tangential_energy[b];
          sums.sliding_contacts += sliding[b] > 0.0;
        }
        if constexpr (Model::needs_rolling_history) sums.rolling_elastic_energy += rolling_energy[b];
      }
    }
    flush();
    if constexpr (Sample) sums.contacts += static_cast<std::int64_t>(count);
  }
  return sums;
}

}  // namespace shearstudy
