// Packing by staged growth and FIRE relaxation; see packing.h.
#include "sim/packing.h"

#include <algorithm>
#include <cmath>
#include <numbers>

#include <fmt/format.h>

#include "sim/contact.h"
#include "sim/random.h"

namespace shearstudy {

namespace {

// Mean of d^3 for diameters uniform in [1 - w/2, 1 + w/2].
double mean_cube_diameter(double w) {
  if (w <= 0.0) return 1.0;
  const double hi = 1.0 + 0.5 * w, lo = 1.0 - 0.5 * w;
  return (std::pow(hi, 4) - std::pow(lo, 4)) / (4.0 * w);
}

struct OverlapStats {
  double max_overlap = 0.0;
  double mean_overlap = 0.0;
  std::size_t contacts = 0;
};

OverlapStats overlap_stats(const Particles& p, const NeighborList& list, const LeesEdwardsBox& box) {
  OverlapStats s;
  double total = 0.0;
  for (std::size_t k = 0; k < list.size(); ++k) {
    const auto i = list.first[k], j = list.second[k];
    double rx = p.x[i] - p.x[j], ry = p.y[i] - p.y[j], rz = p.z[i] - p.z[j];
    box.minimum_image(rx, ry, rz);
    const double overlap = p.radius[i] + p.radius[j] - std::sqrt(rx * rx + ry * ry + rz * rz);
    if (overlap > 0.0) {
      s.max_overlap = std::max(s.max_overlap, overlap);
      total += overlap;
      ++s.contacts;
    }
  }
  s.mean_overlap = s.contacts ? total / static_cast<double>(s.contacts) : 0.0;
  return s;
}

// FIRE minimisation of the frictionless spring energy at fixed radii. Returns the iterations used and whether
// the packing ended unjammed (max overlap below tolerance) or force-balanced.
struct RelaxResult {
  std::int64_t iterations = 0;
  bool converged = false;
};

RelaxResult relax_fire(Particles& p, NeighborList& list, const LeesEdwardsBox& box, double overlap_tolerance,
                       std::int64_t max_iterations) {
  using Frictionless = LinearContact<false, false>;
  // Unit stiffness: the minimiser of sum x_n^2 / 2 does not depend on K_n.
  ContactConstants k;
  k.kn = 1.0;
  const double dt0 = 0.05, dt_max = 0.5;  // the contact time of two unit spheres at K_n = 1 is about 1.6
  const double f_inc = 1.1, f_dec = 0.5, alpha0 = 0.1, f_alpha = 0.99;
  const int n_min = 5;
  double dt = dt0, alpha = alpha0;
  int steps_since_negative = 0;
  const std::size_t n = p.size();
  std::fill(p.ux.begin(), p.ux.end(), 0.0);
  std::fill(p.uy.begin(), p.uy.end(), 0.0);
  std::fill(p.uz.begin(), p.uz.end(), 0.0);
  double max_drift = 0.0;
  RelaxResult result;

  auto forces = [&] {
    std::fill(p.fx.begin(), p.fx.end(), 0.0);
    std::fill(p.fy.begin(), p.fy.end(), 0.0);
    std::fill(p.fz.begin(), p.fz.end(), 0.0);
    compute_contact_forces<Frictionless, false>(p, list, box, k);
  };
  forces();
  for (; result.iterations < max_iterations; ++result.iterations) {
    if (result.iterations % 50 == 0) {
      const OverlapStats stats = overlap_stats(p, list, box);
      if (stats.max_overlap < overlap_tolerance) {
        result.converged = true;
        break;
      }
      // Force balance: no particle carries a net force above 1e-4 of the mean contact force.
      double max_force2 = 0.0;
      for (std::size_t i = 0; i < n; ++i)
        max_force2 = std::max(max_force2, p.fx[i] * p.fx[i] + p.fy[i] * p.fy[i] + p.fz[i] * p.fz[i]);
      if (stats.contacts > 0 && std::sqrt(max_force2) < 1e-4 * k.kn * stats.mean_overlap) {
        result.converged = true;
        break;
      }
    }
    // FIRE: mix the velocity towards the force while the power is positive, stop and slow down when not.
    double power = 0.0, v2 = 0.0, f2 = 0.0;
    for (std::size_t i = 0; i < n; ++i) {
      power += p.fx[i] * p.ux[i] + p.fy[i] * p.uy[i] + p.fz[i] * p.uz[i];
      v2 += p.ux[i] * p.ux[i] + p.uy[i] * p.uy[i] + p.uz[i] * p.uz[i];
      f2 += p.fx[i] * p.fx[i] + p.fy[i] * p.fy[i] + p.fz[i] * p.fz[i];
    }
    if (power > 0.0) {
      const double mix = f2 > 0.0 ? alpha * std::sqrt(v2 / f2) : 0.0;
      for (std::size_t i = 0; i < n; ++i) {
        p.ux[i] = (1.0 - alpha) * p.ux[i] + mix * p.fx[i];
        p.uy[i] = (1.0 - alpha) * p.uy[i] + mix * p.fy[i];
        p.uz[i] = (1.0 - alpha) * p.uz[i] + mix * p.fz[i];
      }
      if (++steps_since_negative > n_min) {
        dt = std::min(dt * f_inc, dt_max);
        alpha *= f_alpha;
      }
    } else {
      steps_since_negative = 0;
      dt *= f_dec;
      alpha = alpha0;
      std::fill(p.ux.begin(), p.ux.end(), 0.0);
      std::fill(p.uy.begin(), p.uy.end(), 0.0);
      std::fill(p.uz.begin(), p.uz.end(), 0.0);
    }
    // Semi-implicit Euler step.
    double max_drift2 = max_drift * max_drift;
    for (std::size_t i = 0; i < n; ++i) {
      p.ux[i] += dt * p.fx[i] * p.inv_mass[i];
      p.uy[i] += dt * p.fy[i] * p.inv_mass[i];
      p.uz[i] += dt * p.fz[i] * p.inv_mass[i];
      p.x[i] += dt * p.ux[i];
      p.y[i] += dt * p.uy[i];
      p.z[i] += dt * p.uz[i];
      box.wrap(p.x[i], p.y[i], p.z[i]);
      p.drift_x[i] += dt * p.ux[i];
      p.drift_y[i] += dt * p.uy[i];
      p.drift_z[i] += dt * p.uz[i];
      max_drift2 = std::max(max_drift2, p.drift_x[i] * p.drift_x[i] + p.drift_y[i] * p.drift_y[i] +
                                            p.drift_z[i] * p.drift_z[i]);
    }
    max_drift = std::sqrt(max_drift2);
    if (list.needs_rebuild(2.0 * max_drift, box)) {
      list.build(p, box, false, false, k.kn, 0.0);
      max_drift = 0.0;
    }
    forces();
  }
  std::fill(p.ux.begin(), p.ux.end(), 0.0);
  std::fill(p.uy.begin(), p.uy.end(), 0.0);
  std::fill(p.uz.begin(), p.uz.end(), 0.0);
  std::fill(p.fx.begin(), p.fx.end(), 0.0);
  std::fill(p.fy.begin(), p.fy.end(), 0.0);
  std::fill(p.fz.begin(), p.fz.end(), 0.0);
  return result;
}

}  // namespace

double particles_at_full_volume(const SceneParams& scene) {
  const double volume = scene.box[0] * scene.box[1] * scene.box[2];
  const double mean_particle_volume = std::numbers::pi / 6.0 * mean_cube_diameter(scene.polydispersity);
  return volume / mean_particle_volume;
}

std::size_t particle_count(const SceneParams& scene) {
  const double volume = scene.box[0] * scene.box[1] * scene.box[2];
  const double mean_particle_volume = std::numbers::pi / 6.0 * mean_cube_diameter(scene.polydispersity);
  return static_cast<std::size_t>(std::llround(scene.volume_fraction * volume / mean_particle_volume));
}

PackingResult build_packing(const SceneParams& scene) {
  const double volume = scene.box[0] * scene.box[1] * scene.box[2];
  const std::size_t n = particle_count(scene);
  if (n < 2) throw PackingError(fmt::format("volume fraction {} gives fewer than 2 particles in this box", scene.volume_fraction));
  const double w = scene.polydispersity;

  // Stratified diameters: the k-th quantile of the uniform distribution, in a seeded random order.
  Random random(scene.seed);
  std::vector<double> diameters(n);
  for (std::size_t k = 0; k < n; ++k)
    diameters[k] = 1.0 + w * ((static_cast<double>(k) + 0.5) / static_cast<double>(n) - 0.5);
  for (std::size_t k = n - 1; k > 0; --k) std::swap(diameters[k], diameters[random.below(k + 1)]);
  double solid = 0.0;
  for (double d : diameters) solid += std::numbers::pi / 6.0 * d * d * d;
  const double exact_scale = std::cbrt(scene.volume_fraction * volume / solid);

  PackingResult result;
  Particles& p = result.particles;
  p.resize(n);
  LeesEdwardsBox box;
  box.a = scene.box[0];
  box.b = scene.box[1];
  box.c = scene.box[2];
  box.shear_rate = 0.0;
  for (std::size_t i = 0; i < n; ++i) {
    p.x[i] = random.uniform(0.0, box.a);
    p.y[i] = random.uniform(0.0, box.b);
    p.z[i] = random.uniform(0.0, box.c);
    const double d = diameters[i] * exact_scale;
    p.mass[i] = std::numbers::pi / 6.0 * d * d * d;
    p.inv_mass[i] = 1.0 / p.mass[i];
  }

  // Grow in stages of about 0.05 in C from a dilute start, each relaxed loosely; the last one strictly.
  const double start_fraction = std::min(scene.volume_fraction, 0.3);
  std::vector<double> stages;
  for (double c = start_fraction; c < scene.volume_fraction - 1e-9; c += 0.05) stages.push_back(c);
  stages.push_back(scene.volume_fraction);
  NeighborList list;
  list.skin = 0.3;
  for (std::size_t s = 0; s < stages.size(); ++s) {
    const double radius_scale = exact_scale * std::cbrt(stages[s] / scene.volume_fraction);
    for (std::size_t i = 0; i < n; ++i) p.radius[i] = 0.5 * diameters[p.id[i]] * radius_scale;
    list.build(p, box, false, false, 1.0, 0.0);
    const bool last = s + 1 == stages.size();
    const RelaxResult relaxed =
        relax_fire(p, list, box, last ? kUnjammedOverlapTolerance : 0.02, last ? 400000 : 5000);
    result.report.iterations += relaxed.iterations;
    if (last && !relaxed.converged)
      throw PackingError(fmt::format("packing at C = {} did not relax within {} FIRE iterations", scene.volume_fraction,
                                     relaxed.iterations));
  }
  for (std::size_t i = 0; i < n; ++i) p.radius[i] = 0.5 * diameters[p.id[i]] * exact_scale;

  const OverlapStats stats = overlap_stats(p, list, box);
  double solid_final = 0.0;
  for (double r : p.radius) solid_final += 4.0 / 3.0 * std::numbers::pi * r * r * r;
  result.report.particles = n;
  result.report.volume_fraction = solid_final / volume;
  result.report.max_overlap = stats.max_overlap;
  result.report.mean_overlap = stats.mean_overlap;
  result.report.coordination = 2.0 * static_cast<double>(stats.contacts) / static_cast<double>(n);
  result.report.jammed = stats.max_overlap >= kUnjammedOverlapTolerance;
  if (stats.max_overlap > kMaxRelaxedOverlap)
    throw PackingError(fmt::format(
        "volume fraction C = {} cannot be reached: the relaxed packing keeps overlaps of {:.3g} D (more than {} D)",
        scene.volume_fraction, stats.max_overlap, kMaxRelaxedOverlap));
  std::fill(p.drift_x.begin(), p.drift_x.end(), 0.0);
  std::fill(p.drift_y.begin(), p.drift_y.end(), 0.0);
  std::fill(p.drift_z.begin(), p.drift_z.end(), 0.0);
  return result;
}

}  // namespace shearstudy
