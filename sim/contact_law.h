// The contact law of one touching pair, as an evaluator: its constants, the inputs gathered for one contact, one
// evaluate function, and the flags that tell the force loop (sim/contact.h) which inputs to gather and which
// per-pair history to keep. The loop, the neighbour list (dashpot constants) and the snapshot's force network
// all call it, so the law is written once.
//
// Signs: n = r_ij / |r_ij| points from j to i; overlap x_n = r_i + r_j - |r_ij| > 0 in contact; forces and
// torques are those on i (j gets -F and the torques given below).
//   Normal (Babic, Shen, Jenkins & Shen 1990; the paper's Eqs. 1-2): F_n = K_n x_n + C_n xdot_n, xdot_n = -v_n,
//     C_n = 2 zeta sqrt(m_eff K_n), zeta = -ln e / sqrt(pi^2 + ln^2 e), m_eff = m_i m_j / (m_i + m_j). The
//     dashpot force is kept when it makes F_n attractive near the end of a contact: that gives a binary head-on
//     collision the restitution e exactly (clipping at zero would raise the effective e; tested).
//   Tangential (the paper's Eqs. 3-4): an incremental spring x_s, dx_s/dt = v_t (relative velocity at the contact
//     point, spins included), kept in the tangent plane; F_s = -K_s x_s, K_s = alpha K_n, capped at
//     mu F_n^e (elastic part only), beyond which the contact slides and x_s shortens to mu F_n^e / K_s.
//     Torque on i: (-r_i n) x F_s; on j: (r_j n) x (-F_s).
//   Rolling resistance (elastic-plastic spring, Iwashita & Oda 1998; Ai, Chen, Rotter & Ooi 2011, model type C;
//     LAMMPS `rolling sds` with gamma_roll = 0): a rolling displacement xi_r, dxi_r/dt = v_r with the rolling
//     velocity v_r = R_eff (w_i - w_j) x n (Wang et al. 2015, Particuology 23, eq. 31), R_eff = r_i r_j / (r_i +
//     r_j), kept in the tangent plane; F_r = -K_r xi_r with K_r = K_s, capped at mu_r F_n^e, beyond which the
//     contact rolls and xi_r shortens to mu_r F_n^e / K_r. Torque on i: R_eff n x F_r (|M_r| <= mu_r F_n^e R_eff);
//     on j the opposite: a couple, no force and no stress. Its power on the spins, F_r . v_r, is what the spring
//     stores (K_r xi_r^2 / 2) less what the slider dissipates (mu_r F_n^e |rolling slip|).
#pragma once

#include <cmath>

namespace shearstudy {

// Material constants of the contact law, in kernel units.
struct ContactConstants {
  double kn = 0.0;            // K_n (= K* in kernel units)
  double ks = 0.0;            // K_s = alpha K_n
  double friction = 0.0;      // mu: |F_s| <= mu K_n x_n (elastic normal force only, as in the paper)
  double zeta = 0.0;          // damping ratio, -ln e / sqrt(pi^2 + ln^2 e)
  double dt = 0.0;            // time step
  double kr = 0.0;            // K_r, rolling stiffness (= K_s)
  double rolling_friction = 0.0;  // mu_r: |F_r| <= mu_r K_n x_n, |M_r| <= mu_r K_n x_n R_eff
};

// The dashpot coefficient C_n = 2 zeta sqrt(m_eff K_n) of a pair of masses m_i, m_j.
inline double dashpot_coefficient(const ContactConstants& k, double mi, double mj) {
  return 2.0 * k.zeta * std::sqrt(k.kn * mi * mj / (mi + mj));
}

// A spring history vector turned into the current tangent plane (normal n), keeping its length:
// 1 / sqrt(1 - q), q = sn^2 / |s|^2 ~ (omega dt)^2, by its series to q^2 (exact to ~q^3).
inline void turn_into_tangent_plane(double& sx, double& sy, double& sz, double nx, double ny, double nz) {
  const double length2 = sx * sx + sy * sy + sz * sz;
  const double sn = sx * nx + sy * ny + sz * nz;
  const double q = sn * sn / (length2 > 0.0 ? length2 : 1.0);
  const double keep_length = 1.0 + q * (0.5 + 0.375 * q);
  sx = (sx - sn * nx) * keep_length;
  sy = (sy - sn * ny) * keep_length;
  sz = (sz - sn * nz) * keep_length;
}

// What the loop gathers for one contact; the members a model does not need are left unset.
struct ContactInput {
  double rx, ry, rz;                 // branch vector r_ij (minimum image)
  double radius_i, radius_j;
  double closing_x, closing_y, closing_z;  // dashpot: lab-frame relative velocity at the force time
  double damping;                    // dashpot: C_n of the pair
  double relative_x, relative_y, relative_z;  // friction: half-step relative velocity, mean flow included
  double spin_x, spin_y, spin_z;     // friction: r_i w_i + r_j w_j (half step)
  double spring_x, spring_y, spring_z;  // friction: stored x_s (zero for a fresh contact)
  double relative_spin_x, relative_spin_y, relative_spin_z;  // rolling: w_i - w_j (half step)
  double rolling_x, rolling_y, rolling_z;  // rolling: stored xi_r (zero for a fresh contact)
};

// What one evaluation gives; the members a model does not compute are left unset.
struct ContactOutput {
  double fx, fy, fz;                 // total contact force on i
  double torque_x, torque_y, torque_z;  // tangential torque on i per unit lever arm (times r_i on i, r_j on j)
  double spring_x, spring_y, spring_z;  // new x_s
  double collision_rate;             // C_n xdot_n^2
  double slip_work;                  // mu F_n^e |slip| over this step (trapezoidal)
  double sliding;                    // 1 at the Coulomb limit, else 0
  double normal_energy, tangential_energy;  // K_n x_n^2 / 2, K_s x_s^2 / 2 (sampling)
  double rolling_torque_x, rolling_torque_y, rolling_torque_z;  // R_eff n x F_r on i, the opposite on j
  double rolling_x, rolling_y, rolling_z;  // new xi_r
  double rolling_slip_work;          // mu_r F_n^e |rolling slip| over this step (trapezoidal)
  double rolling_energy;             // K_r xi_r^2 / 2 (sampling)
};

// The normal law alone: F_n^e = K_n x_n, F_n = F_n^e - C_n v_n, and the dashpot's dissipation rate C_n v_n^2.
struct NormalForce {
  double elastic, total, dissipation_rate;
};
template <bool Dashpot>
inline NormalForce normal_force(const ContactConstants& k, double overlap, double damping, double vn) {
  NormalForce f;
  f.elastic = k.kn * overlap;
  f.total = f.elastic;
  f.dissipation_rate = 0.0;
  if constexpr (Dashpot) {
    f.total -= damping * vn;
    f.dissipation_rate = damping * vn * vn;
  }
  return f;
}

// A history spring advanced by one step and capped: trial s = s_turned + v dt; if K |s| > limit the spring
// shortens to limit / K along s. Returns the slip's work, the slip times the mean of the old and new spring forces
// along it: the trapezoidal form of limit |slip| that the Verlet work sum matches exactly (the new force alone
// leaves an error of first order in dt while F_n^e changes during a collision). Sets slides.
inline double advance_capped_spring(double& sx, double& sy, double& sz, double vx, double vy, double vz,
                                    double stiffness, double limit, double dt, bool& slides) {
  const double turned_x = sx, turned_y = sy, turned_z = sz;
  sx += vx * dt;
  sy += vy * dt;
  sz += vz * dt;
  const double trial_spring2 = sx * sx + sy * sy + sz * sz;
  const double trial2 = stiffness * stiffness * trial_spring2;
  slides = trial2 > limit * limit;
  const double scale = slides ? limit / std::sqrt(trial2) : 1.0;
  const double work =
      slides ? 0.5 * stiffness * (1.0 - scale) * (turned_x * sx + turned_y * sy + turned_z * sz + scale * trial_spring2)
             : 0.0;
  sx *= scale;
  sy *= scale;
  sz *= scale;
  return work;
}

// The linear spring-dashpot law with Coulomb friction and optional rolling resistance; each effect a
// compile-time flag, so a scene pays only for what it uses.
template <bool Friction, bool Dashpot, bool ContactTime = false, bool Rolling = false>
struct LinearContact {
  static constexpr bool needs_tangential_history = Friction;  // incremental spring x_s per pair
  static constexpr bool needs_dashpot = Dashpot;              // C_n per pair, predicted velocities
  static constexpr bool needs_contact_time = ContactTime;     // start time per pair, durations of ended contacts
  static constexpr bool needs_rolling_history = Rolling;      // rolling spring xi_r per pair
  static constexpr bool needs_spin = Friction || Rolling;     // torques and spins
  static constexpr bool needs_contact_flags = Friction || ContactTime || Rolling;  // in_contact per pair

  // The law for one touching pair (see the header comment); with Sample also the elastic energies.
  template <bool Sample>
  static void evaluate(const ContactConstants& k, const ContactInput& in, ContactOutput& out) {
    // |r_ij|^2 again rather than a fourth stored array: the loop's first pass is paid by every listed pair.
    const double distance = std::sqrt(in.rx * in.rx + in.ry * in.ry + in.rz * in.rz);
    const double inv_distance = 1.0 / distance;
    const double nx = in.rx * inv_distance, ny = in.ry * inv_distance, nz = in.rz * inv_distance;
    const double overlap = in.radius_i + in.radius_j - distance;

    // Spins do not change the normal velocity.
    double closing_vn = 0.0, damping = 0.0;
    if constexpr (Dashpot) {
      closing_vn = in.closing_x * nx + in.closing_y * ny + in.closing_z * nz;
      damping = in.damping;
    }
    const NormalForce normal = normal_force<Dashpot>(k, overlap, damping, closing_vn);
    if constexpr (Dashpot) out.collision_rate = normal.dissipation_rate;
    double fx = normal.total * nx, fy = normal.total * ny, fz = normal.total * nz;

    if constexpr (Friction) {
      // Relative velocity of i against j at the contact point: translation, mean flow, and spins with lever
      // arms r_i, r_j along -n and +n; its tangential part.
      double vx = in.relative_x - (in.spin_y * nz - in.spin_z * ny);
      double vy = in.relative_y - (in.spin_z * nx - in.spin_x * nz);
      double vz = in.relative_z - (in.spin_x * ny - in.spin_y * nx);
      const double vn = vx * nx + vy * ny + vz * nz;
      vx -= vn * nx;
      vy -= vn * ny;
      vz -= vn * nz;
      double sx = in.spring_x, sy = in.spring_y, sz = in.spring_z;
      turn_into_tangent_plane(sx, sy, sz, nx, ny, nz);
      bool slides;
      out.slip_work = advance_capped_spring(sx, sy, sz, vx, vy, vz, k.ks, k.friction * normal.elastic, k.dt, slides);
      out.sliding = slides ? 1.0 : 0.0;
      out.spring_x = sx;
      out.spring_y = sy;
      out.spring_z = sz;
      const double spring_force_x = -k.ks * sx, spring_force_y = -k.ks * sy, spring_force_z = -k.ks * sz;
      fx += spring_force_x;
      fy += spring_force_y;
      fz += spring_force_z;
      out.torque_x = -(ny * spring_force_z - nz * spring_force_y);
      out.torque_y = -(nz * spring_force_x - nx * spring_force_z);
      out.torque_z = -(nx * spring_force_y - ny * spring_force_x);
      if constexpr (Sample) out.tangential_energy = 0.5 * k.ks * (sx * sx + sy * sy + sz * sz);
    }

    if constexpr (Rolling) {
      const double reff = in.radius_i * in.radius_j / (in.radius_i + in.radius_j);
      // v_r = R_eff (w_i - w_j) x n; it lies in the tangent plane.
      const double vx = reff * (in.relative_spin_y * nz - in.relative_spin_z * ny);
      const double vy = reff * (in.relative_spin_z * nx - in.relative_spin_x * nz);
      const double vz = reff * (in.relative_spin_x * ny - in.relative_spin_y * nx);
      double sx = in.rolling_x, sy = in.rolling_y, sz = in.rolling_z;
      turn_into_tangent_plane(sx, sy, sz, nx, ny, nz);
      bool rolls;
      out.rolling_slip_work =
          advance_capped_spring(sx, sy, sz, vx, vy, vz, k.kr, k.rolling_friction * normal.elastic, k.dt, rolls);
      out.rolling_x = sx;
      out.rolling_y = sy;
      out.rolling_z = sz;
      const double frx = -k.kr * sx, fry = -k.kr * sy, frz = -k.kr * sz;
      out.rolling_torque_x = reff * (ny * frz - nz * fry);
      out.rolling_torque_y = reff * (nz * frx - nx * frz);
      out.rolling_torque_z = reff * (nx * fry - ny * frx);
      if constexpr (Sample) out.rolling_energy = 0.5 * k.kr * (sx * sx + sy * sy + sz * sz);
    }
    out.fx = fx;
    out.fy = fy;
    out.fz = fz;
    if constexpr (Sample) out.normal_energy = 0.5 * k.kn * overlap * overlap;
  }
};

using GeneralContact = LinearContact<true, true, false, true>;

}  // namespace shearstudy
