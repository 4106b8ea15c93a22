// The parameters of one DEM scene: what physics.md calls C, K*, e, mu, the rolling friction mu_r and the numerical settings.
// Internal units: mean diameter D = 1, density rho = 1, shear rate gammadot = 1. Then K_n = K*, and every
// stress, energy and rate the kernel computes is already the paper's dimensionless X*.
#pragma once

#include <array>
#include <cstdint>
#include <tuple>

namespace shearstudy {

struct SceneParams {
  double volume_fraction = 0.60;  // C: sum of particle volumes / box volume
  double kstar = 1.0e4;           // K* = K_n / (rho D^3 gammadot^2)
  double restitution = 0.7;       // e, 0 < e <= 1; e = 1 means no dashpot
  double friction = 0.5;          // mu >= 0; mu = 0 means no tangential force and no spins
  double rolling_friction = 0.0;  // mu_r >= 0: rolling torque |M_r| <= mu_r F_n^e R_eff; 0 means none
  double stiffness_ratio = 0.8;   // alpha = K_s / K_n
  std::array<double, 3> box{10.0, 10.0, 10.0};  // a x b x c in mean diameters (x flow, y gradient, z vorticity)
  double polydispersity = 0.2;    // diameters uniform in [1 - w/2, 1 + w/2] D; 0 is monodisperse
  int steps_per_contact = 50;     // n_dt: dt = t_c / n_dt, t_c of two mean-size particles
  std::uint64_t seed = 1;         // packing seed; a scene is fully determined by these fields
  // Measure contact durations (the contact time number, mean duration / t_c): an optional kernel effect, so
  // scenes that do not ask pay nothing for it.
  bool measure_contact_time = false;

  // Every field, in the order a checkpoint stores them: the one list that save_state and restore_state walk.
  auto fields() {
    return std::tie(volume_fraction, kstar, restitution, friction, rolling_friction, stiffness_ratio, box,
                    polydispersity, steps_per_contact, seed, measure_contact_time);
  }
  auto fields() const { return const_cast<SceneParams&>(*this).fields(); }
};

// The smallest n_dt that the kernel accepts: below it the dashpot's predicted velocity carries an unstable mode
// in dense, strongly damped flows (docs/model.md, "The stability thresholds").
inline constexpr int kMinStepsPerContact = 20;

}  // namespace shearstudy
