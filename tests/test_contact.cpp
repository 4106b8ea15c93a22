// Binary collisions against the contact law's own predictions: restitution, contact time, the Coulomb bound,
// the dissipation ledger, sliding and sticking; rolling resistance on a compressed ring of spheres.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>

#include "sim/simulation.h"

namespace shearstudy {
namespace {

// Two spheres of diameter d in a large box without shear, just apart along x (1e-6 D), approaching each other.
// The relative velocity has a normal part vn (along x) and a tangential part vt (along y), in D * gammadot
// units; starting at first touch keeps a fast tangential motion from making them miss each other.
Simulation two_sphere_scene(double e, double mu, int n_dt, double vn, double vt, double d = 1.0) {
  SceneParams scene;
  scene.kstar = 1e4;
  scene.restitution = e;
  scene.friction = mu;
  scene.steps_per_contact = n_dt;
  scene.box = {10.0, 10.0, 10.0};
  Particles p;
  p.resize(2);
  p.radius = {0.5 * d, 0.5 * d};
  p.x = {5.0 - 0.5 * d - 5e-7, 5.0 + 0.5 * d + 5e-7};
  p.y = {5.0, 5.0};
  p.z = {5.0, 5.0};
  p.ux = {0.5 * vn, -0.5 * vn};
  p.uy = {0.5 * vt, -0.5 * vt};
  return Simulation(scene, std::move(p), 0.0);
}

struct CollisionOutcome {
  double restitution = 0.0;       // -(v_n after) / (v_n before)
  double contact_time = 0.0;      // from the interpolated first and last touching times
  double normal_impulse = 0.0;    // on particle "a" (id 0), along the contact normal
  double elastic_normal_impulse = 0.0;  // sum of K_n x_n dt
  double tangential_impulse = 0.0;
  double kinetic_energy_lost = 0.0;  // per volume, like the ledger
  double dissipated = 0.0;
  std::int64_t sliding_steps = 0;
  std::int64_t touching_steps = 0;
};

double kinetic_energy(const Simulation& sim) {
  const Particles& p = sim.particles();
  double t = 0.0;
  for (std::size_t i = 0; i < p.size(); ++i) {
    t += 0.5 * p.mass[i] * (p.ux[i] * p.ux[i] + p.uy[i] * p.uy[i] + p.uz[i] * p.uz[i]);
    t += 0.5 * (p.wx[i] * p.wx[i] + p.wy[i] * p.wy[i] + p.wz[i] * p.wz[i]) / p.inv_inertia[i];
  }
  return t / sim.box().volume();
}

CollisionOutcome collide(Simulation sim) {
  auto index_of = [&](std::uint32_t id) { return sim.particles().id[0] == id ? 0u : 1u; };
  auto overlap = [&] {
    const Particles& p = sim.particles();
    const double dx = p.x[1] - p.x[0], dy = p.y[1] - p.y[0], dz = p.z[1] - p.z[0];
    return p.radius[0] + p.radius[1] - std::sqrt(dx * dx + dy * dy + dz * dz);
  };
  const Particles& p = sim.particles();
  const double vn_before = p.ux[index_of(0)] - p.ux[index_of(1)];
  const double energy_before = kinetic_energy(sim);
  CollisionOutcome out;
  double previous = overlap();
  double normal_impulse = 0.0, elastic_normal_impulse = 0.0, tangential_impulse_x = 0.0, tangential_impulse_y = 0.0, tangential_impulse_z = 0.0;
  double start = -1.0, end = -1.0;
  for (int step = 0; step < 100000 && end < 0.0; ++step) {
    const Sample s = sim.advance_and_sample(1);
    const double now = overlap();
    {
      // Impulse on a, split along the current contact normal (from b to a) and across it.
      const std::size_t a = index_of(0), b = index_of(1);
      double nx = p.x[a] - p.x[b], ny = p.y[a] - p.y[b], nz = p.z[a] - p.z[b];
      const double norm = std::sqrt(nx * nx + ny * ny + nz * nz);
      nx /= norm;
      ny /= norm;
      nz /= norm;
      const double fn = p.fx[a] * nx + p.fy[a] * ny + p.fz[a] * nz;
      const double tx = p.fx[a] - fn * nx, ty = p.fy[a] - fn * ny, tz = p.fz[a] - fn * nz;
      normal_impulse += fn * sim.dt();
      elastic_normal_impulse += sim.constants().contact.kn * std::max(0.0, now) * sim.dt();
      tangential_impulse_x += tx * sim.dt();
      tangential_impulse_y += ty * sim.dt();
      tangential_impulse_z += tz * sim.dt();
    }
    if (s[Quantity::coordination] > 0.0) {
      ++out.touching_steps;
      if (s[Quantity::sliding_fraction] > 0.0) ++out.sliding_steps;
    }
    const double t = sim.steps() * sim.dt();
    if (previous <= 0.0 && now > 0.0) start = t - sim.dt() * now / (now - previous);
    if (previous > 0.0 && now <= 0.0) end = t - sim.dt() * now / (now - previous);
    previous = now;
  }
  const std::size_t a = index_of(0), b = index_of(1);
  const double vn_after = p.ux[a] - p.ux[b];
  out.restitution = -vn_after / vn_before;
  out.contact_time = end - start;
  out.normal_impulse = std::abs(normal_impulse);
  out.elastic_normal_impulse = elastic_normal_impulse;
  out.tangential_impulse = std::sqrt(tangential_impulse_x * tangential_impulse_x +
                                     tangential_impulse_y * tangential_impulse_y +
                                     tangential_impulse_z * tangential_impulse_z);
  out.kinetic_energy_lost = energy_before - kinetic_energy(sim);
  out.dissipated = sim.ledger().dissipated();
  return out;
}

class HeadOnCollision : public testing::TestWithParam<double> {};

// The contact starts and ends between time steps; where, relative to the step grid, changes the dashpot's
// impulse by up to about zeta * omega * dt (its force jumps at the contact's edges). So the restitution is
// checked over 16 onset phases: their mean within 1% of e, and the worst phase's error is first order in dt
// (halving dt at least nearly halves it). The contact time is checked at every phase.
TEST_P(HeadOnCollision, ReboundsWithRestitutionEAndLastsTheContactTime) {
  const double e = GetParam();
  double worst_at_50 = 0.0;
  for (int n_dt : {50, 100}) {
    double sum = 0.0, worst = 0.0;
    const int phases = 16;
    for (int phase = 0; phase < phases; ++phase) {
      Simulation sim = two_sphere_scene(e, 0.5, n_dt, 1.0, 0.0);
      // Start a fraction of a step further apart: the gap closes at speed 1.
      const double shift = sim.dt() * (phase + 0.5) / phases;
      Particles& p = sim.particles();
      for (std::size_t i = 0; i < 2; ++i) p.x[i] += (p.id[i] == 0 ? -0.5 : 0.5) * shift;
      const double t_c = sim.constants().mean_pair_contact_time;
      const CollisionOutcome out = collide(std::move(sim));
      EXPECT_NEAR(out.contact_time, t_c, 0.02 * t_c) << "n_dt " << n_dt << " phase " << phase;
      EXPECT_EQ(out.tangential_impulse, 0.0);  // head on: no tangential force at all
      sum += out.restitution;
      worst = std::max(worst, std::abs(out.restitution - e) / e);
    }
    const double mean = sum / phases;
    std::printf("e = %.1f, n_dt = %d: mean restitution %.5f over %d phases, worst phase off by %.2f%%\n", e, n_dt,
                mean, phases, 100.0 * worst);
    EXPECT_NEAR(mean, e, 0.01 * e);
    if (n_dt == 50) worst_at_50 = worst;
    if (n_dt == 100 && worst_at_50 > 1e-6) {
      EXPECT_LT(worst, 0.6 * worst_at_50);
    }
  }
}

INSTANTIATE_TEST_SUITE_P(RestitutionCoefficients, HeadOnCollision, testing::Values(0.1, 0.5, 0.7, 1.0));

TEST(HeadOnCollision, DashpotMakesTheNormalForceAttractiveAtTheEnd) {
  // The kept attractive dashpot force is what gives exactly e; with e = 0.1 it is large enough to see.
  Simulation sim = two_sphere_scene(0.1, 0.0, 50, 1.0, 0.0);
  double most_attractive = 0.0;
  for (int step = 0; step < 400; ++step) {
    sim.advance(1);
    const Particles& p = sim.particles();
    const std::size_t a = p.id[0] == 0 ? 0 : 1;  // particle a sits at lower x: repulsion pushes it to -x
    most_attractive = std::max(most_attractive, p.fx[a]);
  }
  EXPECT_GT(most_attractive, 0.0);
}

TEST(ObliqueCollision, TangentialImpulseStaysBelowMuTimesNormalImpulse) {
  // The Coulomb cap holds at every step against the elastic normal force, so the tangential impulse is bounded
  // by mu times the elastic normal impulse; that equals the whole normal impulse (the dashpot's impulse is C_n
  // times the overlap at the end minus at the start: zero) up to the time discretisation.
  for (double ratio : {0.05, 0.3, 1.0, 3.0, 10.0}) {
    const CollisionOutcome out = collide(two_sphere_scene(0.7, 0.5, 50, 1.0, ratio));
    EXPECT_LE(out.tangential_impulse, 0.5 * out.elastic_normal_impulse * (1.0 + 1e-9)) << "vt/vn = " << ratio;
    EXPECT_NEAR(out.elastic_normal_impulse, out.normal_impulse, 0.01 * out.normal_impulse) << "vt/vn = " << ratio;
    EXPECT_GT(out.tangential_impulse, 0.0);
  }
}

TEST(ObliqueCollision, LedgerDissipationEqualsKineticEnergyLost) {
  double previous_error = 0.0;
  for (int n_dt : {50, 100}) {
    const CollisionOutcome out = collide(two_sphere_scene(0.7, 0.5, n_dt, 1.0, 0.6));
    const double relative_error = std::abs(out.dissipated - out.kinetic_energy_lost) / out.kinetic_energy_lost;
    std::printf("oblique collision, n_dt = %d: ledger dissipation off the kinetic energy lost by %.3e\n", n_dt,
                relative_error);
    if (n_dt == 50) {
      EXPECT_LT(relative_error, 0.005);
    } else {
      EXPECT_LT(relative_error, previous_error);
    }
    previous_error = relative_error;
  }
}

TEST(ObliqueCollision, GrazingCollisionSlidesAtTheCoulombLimit) {
  // Tangential speed far above what the spring can stop within the contact: the contact slides throughout,
  // and the tangential impulse is mu times the normal impulse.
  const CollisionOutcome out = collide(two_sphere_scene(0.7, 0.5, 50, 1.0, 5.0));
  EXPECT_NEAR(out.tangential_impulse, 0.5 * out.normal_impulse, 0.02 * 0.5 * out.normal_impulse);
  EXPECT_GT(out.sliding_steps, out.touching_steps * 9 / 10);
}

TEST(ObliqueCollision, NearNormalCollisionSticks) {
  // A small tangential speed is stopped by the spring well inside the Coulomb cone: the contact sticks for most
  // of its duration (it must slide at the very end, where F_n^e and with it the cap vanish).
  const CollisionOutcome out = collide(two_sphere_scene(0.7, 0.5, 50, 1.0, 0.05));
  EXPECT_LT(out.tangential_impulse, 0.8 * 0.5 * out.normal_impulse);
  EXPECT_LT(out.sliding_steps, out.touching_steps / 4);
}

// ---- Rolling resistance ----

// Three unit spheres in a ring along x, periodic, each pressed into both neighbours by the overlap delta: the
// normal forces balance and the ring stays at rest, so F_n^e = K_n delta is constant. Sphere 0 spins about z at
// omega0; mu = 0, so only rolling torques act on the spins.
struct RollingRing {
  double delta = 0.01, omega0 = 20.0, mu_r = 0.1;
  Simulation sim() const {
    SceneParams scene;
    scene.kstar = 1e4;
    scene.restitution = 0.7;
    scene.friction = 0.0;
    scene.rolling_friction = mu_r;
    const double spacing = 1.0 - delta;
    scene.box = {3.0 * spacing, 3.0, 3.0};
    Particles p;
    p.resize(3);
    p.radius = {0.5, 0.5, 0.5};
    p.x = {0.5 * spacing, 1.5 * spacing, 2.5 * spacing};
    p.y = {1.5, 1.5, 1.5};
    p.z = {1.5, 1.5, 1.5};
    p.wz = {omega0, 0.0, 0.0};
    return Simulation(scene, std::move(p), 0.0);
  }
};

double spin_z_of(const Simulation& sim, std::uint32_t id) {
  const Particles& p = sim.particles();
  for (std::size_t i = 0; i < p.size(); ++i)
    if (p.id[i] == id) return p.wz[i];
  return std::numeric_limits<double>::quiet_NaN();
}

TEST(RollingResistance, ARelativeSpinIsBroughtToRestAtTheRateMuRFnReff) {
  // While the rolling springs slip, each contact's torque is the limit M = mu_r K_n delta R_eff (R_eff = 1/4)
  // against the relative spin: sphere 0, with two contacts, decelerates at 2 M / I and its neighbours speed up at
  // M / I each, so the relative spin w_0 - w_1 falls at 3 M / I and reaches zero at t* = I omega0 / (3 M).
  const RollingRing ring;
  Simulation sim = ring.sim();
  const double inertia = 1.0 / sim.particles().inv_inertia[0];
  const double torque_limit = ring.mu_r * 1e4 * ring.delta * 0.25;
  const double stop_time = inertia * ring.omega0 / (3.0 * torque_limit);
  const double dt = sim.dt();
  ASSERT_GT(stop_time / dt, 100.0) << "too few steps to resolve the deceleration";

  // The deceleration over the slipping part, well after the springs reached their limit and before the stop.
  const auto early = static_cast<std::int64_t>(0.2 * stop_time / dt), late = static_cast<std::int64_t>(0.8 * stop_time / dt);
  sim.advance(early);
  const double w_early = spin_z_of(sim, 0);
  sim.advance(late - early);
  const double w_late = spin_z_of(sim, 0);
  const double rate = (w_early - w_late) / (static_cast<double>(late - early) * dt);
  EXPECT_NEAR(rate, 2.0 * torque_limit / inertia, 1e-6 * rate);

  // The relative spin first reaches zero at t*, to within the few steps the springs took to load.
  std::int64_t step = late;
  while (spin_z_of(sim, 0) - spin_z_of(sim, 1) > 0.0 && step < 3 * late) {
    sim.advance(1);
    ++step;
  }
  EXPECT_NEAR(static_cast<double>(step) * dt, stop_time, 3.0 * dt);

  // Then the ring rolls as one: the spins keep their sum (the torques are couples), and what is left of the
  // relative motion is an elastic oscillation of the springs, bounded by the energy they can hold at the limit,
  // 3 (mu_r F_n^e)^2 / (2 K_r).
  const double energy_bound =
      3.0 * std::pow(ring.mu_r * 1e4 * ring.delta, 2) / (2.0 * sim.constants().contact.kr);
  double worst_relative_energy = 0.0;
  for (int k = 0; k < 2000; ++k) {
    sim.advance(1);
    const double w[3] = {spin_z_of(sim, 0), spin_z_of(sim, 1), spin_z_of(sim, 2)};
    const double mean = (w[0] + w[1] + w[2]) / 3.0;
    EXPECT_NEAR(mean, ring.omega0 / 3.0, 1e-12 * ring.omega0);
    double relative_energy = 0.0;
    for (double wi : w) relative_energy += 0.5 * inertia * (wi - mean) * (wi - mean);
    worst_relative_energy = std::max(worst_relative_energy, relative_energy);
  }
  EXPECT_LT(worst_relative_energy, energy_bound);
  EXPECT_GT(worst_relative_energy, 0.0);

  // The ledger: no work is done (no shear), so the energy lost is what the rolling sliders dissipated, up to the
  // integrator's error (far below the 1% that the sheared scenes' ledgers are held to).
  const Sample s = sim.measure();
  const EnergyLedger& l = sim.ledger();
  EXPECT_GT(l.dissipated_rolling, 0.0);
  EXPECT_EQ(l.dissipated_friction, 0.0);
  EXPECT_NEAR(s[Quantity::E] - l.initial_energy, -l.dissipated(), 1e-4 * l.dissipated());
}

TEST(RollingResistance, WithoutItTheSpinNeverChanges) {
  RollingRing ring;
  ring.mu_r = 0.0;
  Simulation sim = ring.sim();
  sim.advance(500);
  EXPECT_EQ(spin_z_of(sim, 0), ring.omega0) << "mu = mu_r = 0: no torque acts, the spin keeps its value";
  EXPECT_EQ(spin_z_of(sim, 1), 0.0);
  EXPECT_TRUE(sim.neighbors().rolling_spring_x.empty());
}

}  // namespace
}  // namespace shearstudy
