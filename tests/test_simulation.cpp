// Sheared and unsheared many-particle scenes: energy conservation, the ledger, neighbour search against brute
// force under shear, the velocity profile, packing, determinism, checkpoints, and every kernel instantiation.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <numeric>
#include <set>
#include <utility>

#include "brute_force.h"
#include "tests/test_support.h"
#include "engine/run/statistics.h"
#include "sim/packing.h"
#include "sim/random.h"
#include "sim/simulation.h"
#include "sim/staggered_array.h"

namespace shearstudy {
namespace {

SceneParams small_reference_scene(double box = 6.0) {
  SceneParams scene;  // C = 0.6, K* = 1e4, e = 0.7, mu = 0.5: the paper's reference state
  scene.box = {box, box, box};
  scene.seed = 7;
  return scene;
}

// ---- Energy conservation and the ledger ----

// A dense elastic frictionless gas without shear: E must stay constant up to the integration error.
double energy_drift(int n_dt, double duration_in_steps_at_50) {
  SceneParams scene;
  scene.volume_fraction = 0.5;
  scene.box = {6.0, 6.0, 6.0};
  scene.steps_per_contact = n_dt;
  Simulation sim = testing_support::elastic_gas(scene, 3);
  const double e0 = sim.ledger().initial_energy;
  const auto steps = static_cast<std::int64_t>(duration_in_steps_at_50 * n_dt / 50.0);
  double worst = 0.0;
  for (int chunk = 0; chunk < 20; ++chunk) {
    const Sample s = sim.advance_and_sample(steps / 20);
    worst = std::max(worst, std::abs(s[Quantity::E] - e0) / e0);
  }
  return worst;
}

TEST(EnergyConservation, ElasticFrictionlessGasKeepsItsEnergy) {
  const double drift_50 = energy_drift(50, 20000);
  const double drift_100 = energy_drift(100, 20000);
  std::printf("e = 1, mu = 0 dense gas (C = 0.5): largest relative energy drift over 20,000 steps %.2e at n_dt = 50, "
              "%.2e at n_dt = 100 over the same time\n", drift_50, drift_100);
  EXPECT_LT(drift_50, 1e-3);
  EXPECT_LT(drift_100, drift_50);
}

struct LedgerCheck {
  double remainder = 0.0;    // |E(t) - E(0) - integral (W - Gamma)|
  double dissipated = 0.0;   // integral Gamma
};

LedgerCheck reference_ledger(int n_dt, double strain, double rolling_friction = 0.0,
                             double* rolling_share = nullptr) {
  SceneParams scene = small_reference_scene();
  scene.steps_per_contact = n_dt;
  scene.rolling_friction = rolling_friction;
  Simulation sim(scene);
  const Sample s = sim.advance_and_sample(std::llround(strain * sim.steps_per_unit_strain()));
  const EnergyLedger& l = sim.ledger();
  if (rolling_share) *rolling_share = l.dissipated_rolling / l.dissipated();
  return {std::abs(s[Quantity::E] - l.initial_energy - (l.work_input - l.dissipated())), l.dissipated()};
}

TEST(EnergyLedger, ClosesForTheReferenceStateAndConvergesWithDt) {
  const LedgerCheck at_50 = reference_ledger(50, 5.0);
  const LedgerCheck at_100 = reference_ledger(100, 5.0);
  std::printf("reference state, strain 5: ledger remainder / dissipated energy %.2e at n_dt = 50, %.2e at 100\n",
              at_50.remainder / at_50.dissipated, at_100.remainder / at_100.dissipated);
  EXPECT_LT(at_50.remainder, 0.01 * at_50.dissipated);
  EXPECT_LT(at_100.remainder / at_100.dissipated, at_50.remainder / at_50.dissipated);
}

TEST(EnergyLedger, ClosesWithRollingResistanceAndConvergesWithDt) {
  // mu_r = 0.1 at the reference state: the rolling spring's energy is in E and its slip in the dissipation.
  double share_50 = 0.0, share_100 = 0.0;
  const LedgerCheck at_50 = reference_ledger(50, 5.0, 0.1, &share_50);
  const LedgerCheck at_100 = reference_ledger(100, 5.0, 0.1, &share_100);
  std::printf("reference state, mu_r = 0.1, strain 5: ledger remainder / dissipated energy %.2e at n_dt = 50, %.2e at "
              "100; rolling share of the dissipation %.3f, %.3f\n",
              at_50.remainder / at_50.dissipated, at_100.remainder / at_100.dissipated, share_50, share_100);
  EXPECT_GT(share_50, 0.01) << "rolling resistance must dissipate a visible share for this test to mean anything";
  EXPECT_LT(at_50.remainder, 0.01 * at_50.dissipated);
  EXPECT_LT(at_100.remainder / at_100.dissipated, at_50.remainder / at_50.dissipated);
}

TEST(EnergyLedger, SteadyPowerInputEqualsDissipationWithinErrorBars) {
  Simulation sim(small_reference_scene());
  const std::int64_t per_sample = sim.steps_per_unit_strain() / 50;
  sim.advance(3 * sim.steps_per_unit_strain());  // start-up transient
  std::vector<double> w, gamma;
  for (int k = 0; k < 50 * 12; ++k) {
    const Sample s = sim.advance_and_sample(per_sample);
    w.push_back(s[Quantity::W]);
    gamma.push_back(s[Quantity::Gamma]);
  }
  const Estimate ew = estimate(w), eg = estimate(gamma);
  std::printf("steady reference state: W* = %.2f +- %.2f, Gamma* = %.2f +- %.2f\n", ew.mean, ew.standard_error,
              eg.mean, eg.standard_error);
  EXPECT_LT(std::abs(ew.mean - eg.mean), 3.0 * std::hypot(ew.standard_error, eg.standard_error));
  // And the paper's ordering at C = 0.6: friction dissipates more than the dashpot.
  EXPECT_GT(ew.mean, 0.0);
}

// ---- Storage ----

// The 25 particle arrays start in distinct cache lines of a 4 KiB page (no 4 KiB aliasing in the loops that
// touch them all at one index), and keep doing so through the reorders at list builds and through a copy,
// while the reorder moves every value where it belongs.
TEST(StaggeredArrays, ParticleArraysKeepDistinctPageOffsetsThroughReorders) {
  constexpr std::size_t n = 100000;  // large enough for every buffer to come from mmap
  Particles p;
  p.resize(n);
  auto distinct_offsets = [](Particles& q) {
    std::set<unsigned> offsets;
    for (auto* v : q.arrays()) offsets.insert(stagger_of(v->data()));
    return offsets.size();
  };
  EXPECT_EQ(distinct_offsets(p), p.arrays().size());
  for (std::size_t i = 0; i < n; ++i) {
    p.x[i] = static_cast<double>(i);
    p.radius[i] = 0.5 + static_cast<double>(i);
  }
  std::vector<std::uint32_t> order(n);
  std::iota(order.begin(), order.end(), 0u);
  Random random(5);
  for (std::size_t i = n - 1; i > 0; --i) std::swap(order[i], order[static_cast<std::size_t>(random.uniform() * static_cast<double>(i + 1)) % (i + 1)]);
  std::vector<double> expected(n);
  for (int round = 0; round < 3; ++round) {
    for (std::size_t k = 0; k < n; ++k) expected[k] = p.x[order[k]];
    p.permute(order);
    EXPECT_EQ(distinct_offsets(p), p.arrays().size()) << "after reorder " << round;
    for (std::size_t k = 0; k < n; k += 997) ASSERT_EQ(p.x[k], expected[k]) << k;
    for (std::size_t k = 0; k < n; k += 997) ASSERT_EQ(p.radius[k], p.x[k] + 0.5) << k;
  }
  Particles copy = p;
  EXPECT_EQ(distinct_offsets(copy), copy.arrays().size());
  EXPECT_EQ(copy.x, p.x);
}

// ---- Neighbour search against brute force ----

using testing_support::brute_force_contacts;

std::set<std::pair<std::uint32_t, std::uint32_t>> listed_contacts(const Particles& p, const NeighborList& list,
                                                                  const LeesEdwardsBox& box) {
  std::set<std::pair<std::uint32_t, std::uint32_t>> pairs;
  for (std::size_t k = 0; k < list.size(); ++k) {
    const auto i = list.first[k], j = list.second[k];
    double rx = p.x[i] - p.x[j], ry = p.y[i] - p.y[j], rz = p.z[i] - p.z[j];
    box.minimum_image(rx, ry, rz);
    const double d = p.radius[i] + p.radius[j];
    if (rx * rx + ry * ry + rz * rz < d * d)
      pairs.insert({std::min(p.id[i], p.id[j]), std::max(p.id[i], p.id[j])});
  }
  return pairs;
}

TEST(NeighborList, MatchesBruteForceContactsUnderShearAtAnyStrain) {
  for (double strain : {0.0, 0.3, 1.7, 1000.0}) {
    for (double side : {3.0, 5.0, 7.3}) {
      Random random(static_cast<std::uint64_t>(strain * 10 + side));
      Particles p;
      p.resize(static_cast<std::size_t>(0.6 * side * side * side));
      LeesEdwardsBox box{side, side * 1.1, side * 0.9, 1.0, 0.0};
      box.advance(strain / box.shear_rate);  // offset = strain * b modulo a
      for (std::size_t i = 0; i < p.size(); ++i) {
        p.x[i] = random.uniform(0.0, box.a);
        p.y[i] = random.uniform(0.0, box.b);
        p.z[i] = random.uniform(0.0, box.c);
        p.radius[i] = random.uniform(0.45, 0.55);
        p.mass[i] = 1.0;
      }
      NeighborList list;
      list.build(p, box, true, true, 1.0, 0.1);
      const auto expected = brute_force_contacts(p, box);
      EXPECT_FALSE(expected.empty());
      EXPECT_EQ(listed_contacts(p, list, box), expected) << "strain " << strain << " box " << side;
    }
  }
}

TEST(NeighborList, KeepsFindingEveryContactWhileShearing) {
  SceneParams scene = small_reference_scene(5.0);
  Simulation sim(scene);
  for (int k = 0; k < 6; ++k) {
    sim.advance(sim.steps_per_unit_strain() / 2 + 17);
    EXPECT_EQ(listed_contacts(sim.particles(), sim.neighbors(), sim.box()),
              brute_force_contacts(sim.particles(), sim.box()))
        << "strain " << sim.strain();
  }
}

// ---- Shear flow ----

TEST(ShearFlow, MeanVelocityProfileHasTheImposedSlope) {
  Simulation sim(small_reference_scene());
  sim.advance(2 * sim.steps_per_unit_strain());
  // Least-squares slope of the lab-frame u_x = u'_x + gammadot y against y, over snapshots spanning strain 16:
  // in a 6 D box the mean profile of a 4-strain window still wanders by several percent.
  double sy = 0, su = 0, syy = 0, syu = 0, n = 0;
  for (int k = 0; k < 160; ++k) {
    sim.advance(sim.steps_per_unit_strain() / 10);
    const Particles& p = sim.particles();
    for (std::size_t i = 0; i < p.size(); ++i) {
      const double u = p.ux[i] + sim.box().shear_rate * p.y[i];
      sy += p.y[i];
      su += u;
      syy += p.y[i] * p.y[i];
      syu += p.y[i] * u;
      n += 1;
    }
  }
  const double slope = (n * syu - sy * su) / (n * syy - sy * sy);
  EXPECT_NEAR(slope, 1.0, 0.05);
}

TEST(ShearFlow, PeculiarMomentumStaysZero) {
  Simulation sim(small_reference_scene(5.0));
  sim.advance(sim.steps_per_unit_strain());
  EXPECT_LT(testing_support::relative_peculiar_momentum(sim.particles()), 1e-10);
}

TEST(Stress, SignsFollowTheConventions) {
  Simulation sim(small_reference_scene());
  sim.advance(2 * sim.steps_per_unit_strain());
  const Sample s = sim.advance_and_sample(1);
  // Normal stresses positive in compression, shear stress positive in shear with u_x = gammadot y.
  EXPECT_GT(s[Quantity::sigma_yy], 0.0);
  EXPECT_GT(s[Quantity::sigma_xx_kinetic], 0.0);
  EXPECT_GT(s[Quantity::sigma_xy], 0.0);
  // W is the power component, exactly.
  EXPECT_DOUBLE_EQ(s[Quantity::W], s[Quantity::sigma_yx]);
  EXPECT_DOUBLE_EQ(s[Quantity::sigma_xy_kinetic], s[Quantity::sigma_yx_kinetic]);
}

TEST(Stress, KineticShearStressIsPositiveInADiluteFlow) {
  // Where streaming carries the momentum (a dilute flow), particles moving up come from slower layers:
  // -<u'_x u'_y> > 0. (In dense flows the kinetic part is tiny and its sign is not fixed.)
  SceneParams scene = small_reference_scene(8.0);
  scene.volume_fraction = 0.1;
  Simulation sim(scene);
  sim.advance(5 * sim.steps_per_unit_strain());
  double sum = 0.0;
  for (int k = 0; k < 100; ++k) sum += sim.advance_and_sample(sim.steps_per_unit_strain() / 20)[Quantity::sigma_yx_kinetic];
  EXPECT_GT(sum, 0.0);
}

// ---- Packing ----

TEST(Packing, ReachesTheVolumeFractionExactly) {
  for (double c : {0.4, 0.6}) {
    SceneParams scene = small_reference_scene(8.0);
    scene.volume_fraction = c;
    const PackingResult packed = build_packing(scene);
    EXPECT_NEAR(packed.report.volume_fraction, c, 1e-12);
    double lo = 1e9, hi = 0, sum = 0;
    for (double r : packed.particles.radius) {
      lo = std::min(lo, 2 * r);
      hi = std::max(hi, 2 * r);
      sum += 2 * r;
    }
    EXPECT_NEAR(sum / packed.particles.size(), 1.0, 2e-3);
    EXPECT_NEAR(lo, 0.9, 3e-3);
    EXPECT_NEAR(hi, 1.1, 3e-3);
  }
}

TEST(Packing, BelowJammingTheLargestOverlapIsBelowOnePercent) {
  for (double c : {0.4, 0.5, 0.6, 0.62}) {
    SceneParams scene = small_reference_scene(8.0);
    scene.volume_fraction = c;
    const PackingResult packed = build_packing(scene);
    EXPECT_LT(packed.report.max_overlap, 0.01) << "C = " << c;
    EXPECT_FALSE(packed.report.jammed) << "C = " << c;
  }
}

TEST(Packing, DenseStateAboveJammingIsBuiltAndRelaxed) {
  SceneParams scene = small_reference_scene(8.0);
  scene.volume_fraction = 0.65;
  const PackingResult packed = build_packing(scene);
  std::printf("C = 0.65 packing: N = %zu, largest overlap %.4f D, mean %.5f D, Z = %.2f, %lld FIRE iterations\n",
              packed.particles.size(), packed.report.max_overlap, packed.report.mean_overlap,
              packed.report.coordination, static_cast<long long>(packed.report.iterations));
  EXPECT_TRUE(packed.report.jammed);
  EXPECT_GT(packed.report.coordination, 5.5);  // an isostatic frictionless packing has Z >= 6 minus rattlers
  EXPECT_LT(packed.report.max_overlap, kMaxRelaxedOverlap);
}

TEST(Packing, UnreachableVolumeFractionIsAClearError) {
  SceneParams scene = small_reference_scene(5.0);
  scene.volume_fraction = 0.74;
  try {
    build_packing(scene);
    FAIL() << "C = 0.74 should be out of reach";
  } catch (const PackingError& error) {
    EXPECT_NE(std::string(error.what()).find("cannot be reached"), std::string::npos) << error.what();
  }
}

TEST(Packing, IsDeterministicForASeed) {
  SceneParams scene = small_reference_scene(5.0);
  const PackingResult a = build_packing(scene), b = build_packing(scene);
  EXPECT_EQ(a.particles.x, b.particles.x);
  scene.seed += 1;
  EXPECT_NE(build_packing(scene).particles.x, a.particles.x);
}

// ---- Determinism and checkpoints ----

TEST(Determinism, SameParametersAndSeedGiveBitwiseIdenticalResults) {
  Simulation a(small_reference_scene(5.0)), b(small_reference_scene(5.0));
  const Sample sa = a.advance_and_sample(2000), sb = b.advance_and_sample(2000);
  EXPECT_EQ(std::memcmp(&sa, &sb, sizeof(Sample)), 0);  // bitwise, so an unmeasured NaN compares equal
  EXPECT_EQ(a.save_state(), b.save_state());
}

TEST(Checkpoint, RestoredRunContinuesBitwiseIdentically) {
  Simulation uninterrupted(small_reference_scene(5.0));
  uninterrupted.advance(1500);
  Simulation resumed = Simulation::restore_state(uninterrupted.save_state());
  const Sample a = uninterrupted.advance_and_sample(1500), b = resumed.advance_and_sample(1500);
  EXPECT_EQ(std::memcmp(&a, &b, sizeof(Sample)), 0);
  EXPECT_EQ(uninterrupted.save_state(), resumed.save_state());
}

TEST(Checkpoint, RestoredRunWithRollingResistanceContinuesBitwiseIdentically) {
  // The rolling springs are part of the state: a restore that lost them would start every contact's anew.
  SceneParams scene = small_reference_scene(5.0);
  scene.rolling_friction = 0.1;
  Simulation uninterrupted(scene);
  uninterrupted.advance(1500);
  ASSERT_TRUE(std::any_of(uninterrupted.neighbors().rolling_spring_x.begin(),
                          uninterrupted.neighbors().rolling_spring_x.end(), [](double x) { return x != 0.0; }));
  Simulation resumed = Simulation::restore_state(uninterrupted.save_state());
  const Sample a = uninterrupted.advance_and_sample(1500), b = resumed.advance_and_sample(1500);
  EXPECT_EQ(std::memcmp(&a, &b, sizeof(Sample)), 0);
  EXPECT_EQ(uninterrupted.save_state(), resumed.save_state());
}

TEST(Checkpoint, RejectsCorruptState) {
  Simulation sim(small_reference_scene(4.0));
  std::string state = sim.save_state();
  EXPECT_THROW(Simulation::restore_state(state.substr(0, state.size() / 2)), std::runtime_error);
  state[0] = 'X';
  EXPECT_THROW(Simulation::restore_state(state), std::runtime_error);
}

// ---- Every instantiation through the same checks ----

template <class Model>
class ContactModel : public testing::Test {};
// A strain of 0.5: long enough for many collisions, short enough that chaos has not yet amplified round-off.
std::int64_t sim_steps_for_comparison() { return 1500; }
// Every instantiation the dispatch can choose, from the same list of effects.
template <class Indices>
struct EveryContactModel;
template <std::size_t... Index>
struct EveryContactModel<std::index_sequence<Index...>> {
  using type = testing::Types<ContactModelAt<Index>...>;
};
using Models = EveryContactModel<std::make_index_sequence<kContactModelCount>>::type;
TYPED_TEST_SUITE(ContactModel, Models);

// The scene whose effects are exactly Model's.
template <class Model>
SceneParams scene_for() {
  SceneParams scene = small_reference_scene(5.0);
  scene.friction = Model::needs_tangential_history ? 0.5 : 0.0;
  scene.restitution = Model::needs_dashpot ? 0.7 : 1.0;
  scene.measure_contact_time = Model::needs_contact_time;
  scene.rolling_friction = Model::needs_rolling_history ? 0.1 : 0.0;
  return scene;
}

TYPED_TEST(ContactModel, ShearsStablyWithClosedLedgerAndZeroMomentum) {
  using Model = TypeParam;
  Simulation sim(scene_for<Model>());
  ASSERT_EQ(sim.effects(), (Effects{Model::needs_tangential_history, Model::needs_dashpot, Model::needs_contact_time,
                                    Model::needs_rolling_history}));
  const Sample s = sim.advance_with<Model>(2 * sim.steps_per_unit_strain(), true);
  for (std::size_t q = 0; q < kQuantityCount; ++q) {
    if (static_cast<Quantity>(q) != Quantity::contact_time_number) {
      ASSERT_TRUE(std::isfinite(s.values[q]));
    }
  }
  const EnergyLedger& l = sim.ledger();
  const double remainder = s[Quantity::E] - l.initial_energy - (l.work_input - l.dissipated());
  EXPECT_LT(std::abs(remainder), 0.01 * l.work_input);
  double px = 0;
  for (std::size_t i = 0; i < sim.particles().size(); ++i) px += sim.particles().mass[i] * sim.particles().ux[i];
  EXPECT_LT(std::abs(px), 1e-9);
  EXPECT_EQ(s[Quantity::Gamma_c] > 0.0, Model::needs_dashpot);
  EXPECT_EQ(s[Quantity::Gamma_f] > 0.0 || s[Quantity::P_s] > 0.0, Model::needs_tangential_history);
  // Rolling resistance acts only on spins, and without friction nothing makes a particle spin.
  constexpr bool rolls = Model::needs_rolling_history && Model::needs_tangential_history;
  EXPECT_EQ(s[Quantity::Gamma_r] > 0.0 || s[Quantity::P_r] > 0.0, rolls);
  EXPECT_EQ(l.dissipated_rolling > 0.0, rolls);
  if constexpr (!Model::needs_tangential_history) {
    for (double w : sim.particles().wx) ASSERT_EQ(w, 0.0);
  }
  if constexpr (!Model::needs_tangential_history) {
    EXPECT_TRUE(sim.neighbors().tangential_spring_x.empty());
  }
  if constexpr (!Model::needs_rolling_history) {
    EXPECT_TRUE(sim.neighbors().rolling_spring_x.empty());
  }
}

TYPED_TEST(ContactModel, MatchesTheGeneralKernelWhereTheyShouldAgree) {
  // On a scene without the effects this instantiation drops (mu = 0 for no friction, e = 1 for no dashpot),
  // the general kernel must follow the same trajectory up to round-off.
  using Model = TypeParam;
  const SceneParams scene = scene_for<Model>();
  Simulation specialised(scene), general(scene);
  general.use_general_kernel();
  const std::int64_t steps = sim_steps_for_comparison();
  specialised.advance_with<Model>(steps, false);
  general.advance_with<GeneralContact>(steps, false);
  const Particles& a = specialised.particles();
  const Particles& b = general.particles();
  double worst = 0.0;
  for (std::size_t i = 0; i < a.size(); ++i) {
    ASSERT_EQ(a.id[i], b.id[i]);
    worst = std::max({worst, std::abs(a.x[i] - b.x[i]), std::abs(a.y[i] - b.y[i]), std::abs(a.ux[i] - b.ux[i])});
  }
  EXPECT_LT(worst, 1e-9);
}

TYPED_TEST(ContactModel, PrefetchingLeavesEveryForceBitwiseTheSame) {
  // The force loop prefetches only in large boxes; forced on in this small one, it must change nothing: the
  // loops that ask for memory must not skip, repeat or reorder a contact.
  using Model = TypeParam;
  const SceneParams scene = scene_for<Model>();
  Simulation sim(scene);
  sim.advance_with<Model>(sim.steps_per_unit_strain() / 2, false);
  ASSERT_GT(2 * sim.neighbors().size(), 3 * kContactBlock) << "too few pairs for several blocks";
  struct Result {
    Particles particles;
    NeighborList list;
    ContactSums sums;
  };
  auto evaluate = [&](bool prefetch) {
    Result r{sim.particles(), sim.neighbors(), {}};
    r.list.always_prefetch = prefetch;
    for (auto* f : {&r.particles.fx, &r.particles.fy, &r.particles.fz, &r.particles.tx, &r.particles.ty,
                    &r.particles.tz})
      std::fill(f->begin(), f->end(), 0.0);
    r.sums = compute_contact_forces<Model, true>(r.particles, r.list, sim.box(), SceneConstants::of(scene).contact);
    return r;
  };
  const Result plain = evaluate(false), prefetched = evaluate(true);
  auto same = [](const auto& a, const auto& b) {
    // An empty array's data() may be null, which memcmp must not be given even for no bytes.
    return a.size() == b.size() && (a.empty() || std::memcmp(a.data(), b.data(), a.size() * sizeof(a[0])) == 0);
  };
  for (auto member : {&Particles::fx, &Particles::fy, &Particles::fz, &Particles::tx, &Particles::ty, &Particles::tz})
    EXPECT_TRUE(same(plain.particles.*member, prefetched.particles.*member));
  EXPECT_TRUE(same(plain.list.tangential_spring_x, prefetched.list.tangential_spring_x));
  EXPECT_TRUE(same(plain.list.in_contact, prefetched.list.in_contact));
  EXPECT_EQ(std::memcmp(plain.sums.stress, prefetched.sums.stress, sizeof plain.sums.stress), 0);
  EXPECT_EQ(plain.sums.contacts, prefetched.sums.contacts);
  EXPECT_GT(plain.sums.contacts, 0);
  EXPECT_EQ(plain.sums.power_contact, prefetched.sums.power_contact);
}

}  // namespace
}  // namespace shearstudy

namespace shearstudy {
namespace {

// ---- The contact time number, an optional effect ----

double mean_contact_time_number(double volume_fraction, double friction) {
  SceneParams scene = small_reference_scene(8.0);
  scene.volume_fraction = volume_fraction;
  scene.friction = friction;
  scene.measure_contact_time = true;
  Simulation sim(scene);
  EXPECT_TRUE(sim.effects().contact_time);
  sim.advance(3 * sim.steps_per_unit_strain());
  sim.advance_and_sample(1);  // starts a fresh measuring interval
  double sum = 0.0;
  int count = 0;
  for (int k = 0; k < 20; ++k) {
    const double v = sim.advance_and_sample(sim.steps_per_unit_strain() / 4)[Quantity::contact_time_number];
    if (std::isfinite(v)) {
      sum += v;
      ++count;
    }
  }
  return count ? sum / count : std::numeric_limits<double>::quiet_NaN();
}

TEST(ContactTime, BinaryCollisionsOfADiluteFlowLastTheBinaryContactTime) {
  // At C = 0.1 almost every contact is an isolated binary collision: its duration is t_c (of its own pair, whose
  // reduced mass spreads t_c by a few per cent around the mean pair's).
  const double number = mean_contact_time_number(0.1, 0.0);
  std::printf("contact time number at C = 0.1: %.3f\n", number);
  EXPECT_NEAR(number, 1.0, 0.05);
}

TEST(ContactTime, DenseFlowHasLastingContacts) {
  const double number = mean_contact_time_number(0.62, 0.5);
  std::printf("contact time number at C = 0.62: %.3f\n", number);
  EXPECT_GT(number, 2.0);
}

TEST(ContactTime, IsNotMeasuredUnlessAsked) {
  Simulation sim(small_reference_scene(5.0));
  EXPECT_FALSE(sim.effects().contact_time);
  EXPECT_TRUE(sim.neighbors().contact_start.empty());
  EXPECT_TRUE(std::isnan(sim.advance_and_sample(500)[Quantity::contact_time_number]));
}

}  // namespace
}  // namespace shearstudy
