// The contact law (physics.md, "Contact law"; Babic, Shen, Jenkins & Shen 1990; the paper's Eqs. 1-4) and the
// force loop over the Verlet list. The loop is one template; the effects a scene uses are compile-time flags of
// LinearContact, so a mu = 0 scene carries no tangential history and no spins, and an e = 1 scene no dashpot.
//
// Sign conventions: n = r_ij / |r_ij| points from j to i; overlap x_n = r_i + r_j - |r_ij| > 0 in contact; the
// normal force on i is F_n n with F_n = K_n x_n + C_n xdot_n (xdot_n = -v_n, the overlap rate). The dashpot
// force is kept when it makes F_n attractive near the end of a contact: that is what gives a binary head-on
// collision the restitution e exactly (clipping at zero would raise the effective e; tested).
#pragma once

#include <cmath>
#include <cstdint>

#include "sim/lees_edwards.h"
#include "sim/neighbor_list.h"
#include "sim/particles.h"

namespace shearstudy {

template <bool Friction, bool Dashpot>
struct LinearContact {
  static constexpr bool needs_tangential_history = Friction;  // incremental spring x_s per pair
  static constexpr bool needs_spin = Friction;                // torques and spins
  static constexpr bool needs_dashpot = Dashpot;              // C_n per pair, predicted velocities
};

using GeneralContact = LinearContact<true, true>;

// Material constants of the contact law, in kernel units.
struct ContactConstants {
  double kn = 0.0;            // K_n (= K* in kernel units)
  double ks = 0.0;            // K_s = alpha K_n
  double friction = 0.0;      // mu: |F_s| <= mu K_n x_n (elastic normal force only, as in the paper)
  double zeta = 0.0;          // damping ratio, -ln e / sqrt(pi^2 + ln^2 e)
  double dt = 0.0;            // time step
};

// What one force evaluation adds up. The ledger terms are summed every step; the rest only when sampling.
struct ContactSums {
  // Ledger, every step.
  double power_contact = 0.0;           // -sum r_ij,y f_ij,x: contact part of V * W / gammadot
  double collision_dissipation_rate = 0.0;  // sum C_n xdot_n^2 at the force time
  double friction_dissipation = 0.0;    // sum mu F_n^e |slip| over this step (an energy, not a rate)
  // Sampling only.
  double stress[3][3] = {};             // sum r_a f_b over contacts (the virial, not yet divided by V)
  double normal_elastic_energy = 0.0;   // sum K_n x_n^2 / 2
  double tangential_elastic_energy = 0.0;  // sum K_s x_s^2 / 2
  std::int64_t contacts = 0;
  std::int64_t sliding_contacts = 0;
};

// Computes the contact forces (and torques with friction) for every listed pair into p.fx.. (and p.tx..),
// which must be zero on entry. Tangential springs are advanced with the half-step velocities in p.ux.. and
// p.wx.. (their displacement over the step is exactly v_{n+1/2} dt in velocity Verlet); the dashpot uses the
// predicted velocities p.predicted_u*.
template <class Model, bool Sample>
ContactSums compute_contact_forces(Particles& p, NeighborList& list, const LeesEdwardsBox& box,
                                   const ContactConstants& k) {
  ContactSums sums;
  const std::size_t pairs = list.size();
  const std::uint32_t* first = list.first.data();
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
  const double* pair_damping = list.damping.data();

  // Pass 1 over every listed pair: branch vector (minimum image across the sheared images) and whether the
  // pair touches, compacted without a branch into the scratch arrays. Roughly half the listed pairs touch, so a
  // branch here would be mispredicted often.
  // Raw pointers, hoisted: the byte stores below may alias anything, so members would be reloaded each pair.
  std::uint32_t* touching_pair = list.touching_pair.data();
  double* touching_rx = list.touching_rx.data();
  double* touching_ry = list.touching_ry.data();
  double* touching_rz = list.touching_rz.data();
  double* touching_r2 = list.touching_r2.data();
  std::uint8_t* touching_fresh = list.touching_fresh.data();
  std::uint8_t* in_contact = list.in_contact.data();
  const LeesEdwardsBox image = box;
  std::size_t touching = 0;
  for (std::size_t pair = 0; pair < pairs; ++pair) {
    const std::uint32_t i = first[pair];
    const std::uint32_t j = second[pair];
    double rx = x[i] - x[j], ry = y[i] - y[j], rz = z[i] - z[j];
    image.minimum_image_in_box(rx, ry, rz);
    const double r2 = rx * rx + ry * ry + rz * rz;
    const double contact_distance = radius[i] + radius[j];
    const bool is_touching = r2 < contact_distance * contact_distance;
    touching_pair[touching] = static_cast<std::uint32_t>(pair);
    touching_rx[touching] = rx;
    touching_ry[touching] = ry;
    touching_rz[touching] = rz;
    touching_r2[touching] = r2;
    if constexpr (Model::needs_tangential_history) {
      touching_fresh[touching] = !in_contact[pair];
      in_contact[pair] = is_touching;
    }
    touching += is_touching;
  }

  // Pass 2 over the touching pairs: the contact law.
  for (std::size_t c = 0; c < touching; ++c) {
    const std::uint32_t pair = touching_pair[c];
    const std::uint32_t i = first[pair];
    const std::uint32_t j = second[pair];
    const double rx = touching_rx[c], ry = touching_ry[c], rz = touching_rz[c];
    const double r2 = touching_r2[c];
    const double contact_distance = radius[i] + radius[j];
    const double distance = std::sqrt(r2);
    const double inv_distance = 1.0 / distance;
    const double nx = rx * inv_distance, ny = ry * inv_distance, nz = rz * inv_distance;
    const double overlap = contact_distance - distance;

    // Normal spring: F_n^e = K_n x_n.
    const double elastic_normal_force = k.kn * overlap;
    double normal_force = elastic_normal_force;
    if constexpr (Model::needs_dashpot) {
      // Dashpot: F_n^v = C_n xdot_n, with the relative normal velocity at the force time (lab frame: the mean
      // flow adds gammadot r_y along x). Spins do not change the normal velocity.
      const double vn = (predicted_ux[i] - predicted_ux[j] + gd * ry) * nx +
                        (predicted_uy[i] - predicted_uy[j]) * ny + (predicted_uz[i] - predicted_uz[j]) * nz;
      const double damping = pair_damping[pair];
      normal_force -= damping * vn;
      sums.collision_dissipation_rate += damping * vn * vn;
    }
    double force_x = normal_force * nx, force_y = normal_force * ny, force_z = normal_force * nz;

    if constexpr (Model::needs_tangential_history) {
      // Relative velocity of i against j at the contact point (half-step velocities): translation, mean flow,
      // and spins with lever arms r_i, r_j along -n and +n.
      const double spin_x = radius[i] * wx[i] + radius[j] * wx[j];
      const double spin_y = radius[i] * wy[i] + radius[j] * wy[j];
      const double spin_z = radius[i] * wz[i] + radius[j] * wz[j];
      double vx = ux[i] - ux[j] + gd * ry - (spin_y * nz - spin_z * ny);
      double vy = uy[i] - uy[j] - (spin_z * nx - spin_x * nz);
      double vz = uz[i] - uz[j] - (spin_x * ny - spin_y * nx);
      const double vn = vx * nx + vy * ny + vz * nz;
      vx -= vn * nx;
      vy -= vn * ny;
      vz -= vn * nz;

      // Tangential spring: turn the stored x_s into the current tangent plane, keeping its length, then add
      // the tangential displacement of this step.
      double sx = 0.0, sy = 0.0, sz = 0.0;
      if (!touching_fresh[c]) {
        sx = spring_x[pair];
        sy = spring_y[pair];
        sz = spring_z[pair];
      }
      const double length2 = sx * sx + sy * sy + sz * sz;
      if (length2 > 0.0) {
        const double sn = sx * nx + sy * ny + sz * nz;
        sx -= sn * nx;
        sy -= sn * ny;
        sz -= sn * nz;
        // Restore the length: 1 / sqrt(1 - q) with q = sn^2 / |x_s|^2, which the pair's rotation in one step
        // keeps tiny (q ~ (omega dt)^2); the series to q^2 is exact to ~q^3 and saves a square root.
        const double q = sn * sn / length2;
        const double keep_length = 1.0 + q * (0.5 + 0.375 * q);
        sx *= keep_length;
        sy *= keep_length;
        sz *= keep_length;
      }
      const double turned_x = sx, turned_y = sy, turned_z = sz;
      sx += vx * k.dt;
      sy += vy * k.dt;
      sz += vz * k.dt;

      // Coulomb cap on the elastic normal force (paper Eq. 4): beyond it the contact slides, the force is
      // mu F_n^e along the trial force, and the spring shortens to |x_s| = mu F_n^e / K_s. The friction
      // dissipation of the step is the slip times the mean of the old and new spring forces along it: the
      // trapezoidal form of mu F_n^e |slip| that the Verlet work sum matches exactly. (Taking the new force alone
      // leaves an error of first order in dt while F_n^e changes during a collision.)
      double spring_force_x = -k.ks * sx, spring_force_y = -k.ks * sy, spring_force_z = -k.ks * sz;
      const double trial2 = spring_force_x * spring_force_x + spring_force_y * spring_force_y +
                            spring_force_z * spring_force_z;
      const double coulomb_limit = k.friction * elastic_normal_force;
      if (trial2 > coulomb_limit * coulomb_limit) {
        const double trial = std::sqrt(trial2);
        const double scale = coulomb_limit / trial;
        const double trial_spring2 = trial2 / (k.ks * k.ks);
        sums.friction_dissipation += 0.5 * k.ks * (1.0 - scale) *
                                     (turned_x * sx + turned_y * sy + turned_z * sz + scale * trial_spring2);
        sx *= scale;
        sy *= scale;
        sz *= scale;
        spring_force_x *= scale;
        spring_force_y *= scale;
        spring_force_z *= scale;
        if constexpr (Sample) ++sums.sliding_contacts;
      }
      spring_x[pair] = sx;
      spring_y[pair] = sy;
      spring_z[pair] = sz;
      force_x += spring_force_x;
      force_y += spring_force_y;
      force_z += spring_force_z;

      // Torque on i: (-r_i n) x F_s; on j: (r_j n) x (-F_s), the same direction scaled by r_j.
      const double torque_x = -(ny * spring_force_z - nz * spring_force_y);
      const double torque_y = -(nz * spring_force_x - nx * spring_force_z);
      const double torque_z = -(nx * spring_force_y - ny * spring_force_x);
      tx[i] += radius[i] * torque_x;
      ty[i] += radius[i] * torque_y;
      tz[i] += radius[i] * torque_z;
      tx[j] += radius[j] * torque_x;
      ty[j] += radius[j] * torque_y;
      tz[j] += radius[j] * torque_z;
      if constexpr (Sample) sums.tangential_elastic_energy += 0.5 * k.ks * (sx * sx + sy * sy + sz * sz);
    }

    fx[i] += force_x;
    fy[i] += force_y;
    fz[i] += force_z;
    fx[j] -= force_x;
    fy[j] -= force_y;
    fz[j] -= force_z;
    sums.power_contact -= ry * force_x;

    if constexpr (Sample) {
      const double r[3] = {rx, ry, rz};
      const double f[3] = {force_x, force_y, force_z};
      for (int a = 0; a < 3; ++a)
        for (int b = 0; b < 3; ++b) sums.stress[a][b] += r[a] * f[b];
      sums.normal_elastic_energy += 0.5 * k.kn * overlap * overlap;
      ++sums.contacts;
    }
  }
  return sums;
}

}  // namespace shearstudy
