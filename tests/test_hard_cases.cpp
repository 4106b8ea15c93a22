// Hard cases stay numerically stable (issue 6): the corners of the parameter space (K* in {1e2, 1e6} x
// C in {0.40, 0.65} x e in {0.1, 1} x mu in {0, 0.75}) packed and sheared to strain 2, a small system sheared to
// a very large strain, and the smallest time-step resolution n_dt the kernel accepts, with what goes wrong far
// below it. Self-contained: the brute-force geometry here shares no code with the kernel's minimum image.
#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <set>
#include <string>
#include <utility>
#include <vector>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "brute_force.h"
#include "tests/test_support.h"
#include "engine/run/run_simulation.h"
#include "engine/study/study.h"
#include "sim/packing.h"
#include "sim/random.h"
#include "sim/simulation.h"

namespace shearstudy {
namespace {

// ---- Independent checks of a state ----

bool every_particle_array_is_finite(Particles& p) {
  for (const auto* v : p.arrays())
    for (double value : *v)
      if (!std::isfinite(value)) return false;
  return true;
}

bool every_sample_value_is_finite(const Sample& s) {
  // The contact time number is NaN by design unless a scene measures it.
  bool finite = std::isfinite(s.strain);
  for (std::size_t q = 0; q < kQuantityCount; ++q)
    if (static_cast<Quantity>(q) != Quantity::contact_time_number) finite = finite && std::isfinite(s.values[q]);
  return finite;
}

// Every centre inside the half-open box [0, a) x [0, b) x [0, c).
bool every_particle_inside(const Particles& p, const LeesEdwardsBox& box) {
  for (std::size_t i = 0; i < p.size(); ++i)
    if (!(p.x[i] >= 0.0 && p.x[i] < box.a && p.y[i] >= 0.0 && p.y[i] < box.b && p.z[i] >= 0.0 && p.z[i] < box.c))
      return false;
  return true;
}

// The ids are 0..N-1, each once: reordering at list builds lost no particle and duplicated none.
bool ids_are_a_permutation(const Particles& p) {
  std::vector<std::uint32_t> ids = p.id;
  std::sort(ids.begin(), ids.end());
  for (std::size_t i = 0; i < ids.size(); ++i)
    if (ids[i] != i) return false;
  return ids.size() == p.size();
}

// Squared distance between i and the nearest image of j: each of the three y images (which carry the
// Lees-Edwards x shift), with the nearest x and z images of that y image. No use of the box's minimum image.
double nearest_image_distance2(const Particles& p, const LeesEdwardsBox& box, std::size_t i, std::size_t j) {
  double best = 1e300;
  for (int iy = -1; iy <= 1; ++iy) {
    double dx = p.x[i] - (p.x[j] + iy * box.offset);
    const double dy = p.y[i] - (p.y[j] + iy * box.b);
    double dz = p.z[i] - p.z[j];
    dx -= box.a * std::round(dx / box.a);
    dz -= box.c * std::round(dz / box.c);
    best = std::min(best, dx * dx + dy * dy + dz * dz);
  }
  return best;
}

// The largest overlap r_i + r_j - |r_ij| over all pairs (in D), independent of the neighbour list.
double largest_overlap(const Particles& p, const LeesEdwardsBox& box) {
  double largest = 0.0;
  for (std::size_t i = 0; i < p.size(); ++i)
    for (std::size_t j = i + 1; j < p.size(); ++j)
      largest = std::max(largest, p.radius[i] + p.radius[j] - std::sqrt(nearest_image_distance2(p, box, i, j)));
  return largest;
}

using testing_support::brute_force_contacts;
using testing_support::IdPairs;
using testing_support::relative_peculiar_momentum;

// Every pair the Verlet list holds, by ids, whether touching or not.
IdPairs listed_pairs(const Particles& p, const NeighborList& list) {
  IdPairs pairs;
  for (std::size_t k = 0; k < list.size(); ++k) {
    const std::uint32_t a = p.id[list.first[k]], b = p.id[list.second[k]];
    pairs.insert({std::min(a, b), std::max(a, b)});
  }
  return pairs;
}

// E(t) - E(0) - (work input - dissipated): what the ledger leaves unexplained.
double ledger_remainder(const Sample& now, const EnergyLedger& ledger) {
  return now[Quantity::E] - ledger.initial_energy - (ledger.work_input - ledger.dissipated());
}

double seconds_since(std::chrono::steady_clock::time_point start) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
}

// ---- 1. The matrix of corner scenes ----

struct CornerScene {
  double kstar;
  double volume_fraction;
  double restitution;
  double friction;
};

// A small box, so that the 16 scenes take seconds: 48 particles at C = 0.40 and 79 at C = 0.65. The minimum image
// needs every side above twice the list range (2 x (1.1 + 0.3) D) and studies may go down to 3 D; 3 D runs too
// (with the same figures), but 20 particles at C = 0.40 are hardly a flow.
constexpr double kMatrixBox = 4.0;
constexpr double kMatrixStrain = 2.0;
constexpr double kMatrixSampleInterval = 0.01;  // strain between checks: 200 per scene

// Largest overlap allowed at any sample, in D, with the physics behind each bound. The issue asks for 10% of D;
// that holds where the physics allows it, and the other corners state their own bound (measured maxima over
// seeds 1-8 at this box, n_dt = 50, in brackets).
// - Below jamming (C = 0.40) the flow is collisional: a collision at relative normal speed v reaches
//   x_max = v sqrt(m_eff / K_n) (e = 1; less with a dashpot), x_max / D = 0.051 v* sqrt(1e2 / K*) for a
//   mean-size pair. The sheared gas reaches v* ~ 6 (the e = 1 gas heats without limit), so at K* = 1e6 the
//   overlaps stay far below 10% [0.0045 D], while at K* = 1e2 the particles are soft: up to 0.3 D [0.20 D].
// - Above jamming (C = 0.65) the overlaps are geometric, nearly independent of K* (the quasi-static regime,
//   sigma* ~ K*): at constant volume the shear must compress the packing past its jamming fraction (about
//   0.59 with mu = 0.75, 0.64 without), a mean overlap of about (C - C_J) / (3 C_J) D ~ 0.035 D [0.035-0.045 D
//   at K* = 1e6, mu = 0.75], whose force chains carry up to ~6 times the mean: 0.35 D [0.26 D]. At K* = 1e2
//   the soft collisions of the first item add to it: 0.5 D [0.37 D].
// A list that misses a contact lets a pair pass through each other (overlaps up to a diameter), and an
// unstable step blows the overlaps up: both break these bounds.
double overlap_bound(const CornerScene& s) {
  const bool soft = s.kstar < 1e3;
  if (s.volume_fraction < 0.5) return soft ? 0.30 : 0.10;
  return soft ? 0.50 : 0.35;
}

struct MatrixRow {
  CornerScene scene;
  std::size_t particles = 0;
  std::int64_t steps = 0;
  double max_overlap = 0.0;
  double overlap_limit = 0.0;
  double momentum = 0.0;          // largest relative peculiar momentum over the samples
  double ledger = 0.0;            // |remainder| / max(work input, dissipated) at the end
  double ledger_worst = 0.0;      // the largest ledger_open_fraction over the samples (the instability check)
  double packing_seconds = 0.0;
  double shear_seconds = 0.0;
};

std::vector<MatrixRow>& matrix_rows() {
  static std::vector<MatrixRow> rows;
  return rows;
}

void print_matrix_header() {
  std::printf("%-6s %-5s %-4s %-5s %4s %7s %9s %7s %9s %9s %9s %6s %6s\n", "K*", "C", "e", "mu", "N", "steps",
              "max x_n/D", "bound", "|P|/m|u|", "ledger", "worst", "pack s", "shear s");
}

void print_matrix_row(const MatrixRow& r) {
  std::printf("%-6.0e %-5.2f %-4.1f %-5.2f %4zu %7lld %9.2e %7.3f %9.1e %9.1e %9.1e %6.2f %6.2f\n",
              r.scene.kstar, r.scene.volume_fraction, r.scene.restitution, r.scene.friction, r.particles,
              static_cast<long long>(r.steps), r.max_overlap, r.overlap_limit, r.momentum, r.ledger, r.ledger_worst,
              r.packing_seconds, r.shear_seconds);
}

// A fixture of its own (GoogleTest wants one per suite), named so that --gtest_filter='HardCases*' selects it.
class HardCasesMatrix : public testing::TestWithParam<CornerScene> {
 protected:
  static void TearDownTestSuite() {
    if (matrix_rows().empty()) return;
    std::printf("\nHard-case matrix: box %.0f D, n_dt = 50, sheared to strain %.0f\n", kMatrixBox, kMatrixStrain);
    print_matrix_header();
    for (const MatrixRow& row : matrix_rows()) print_matrix_row(row);
    std::fflush(stdout);
  }
};

TEST_P(HardCasesMatrix, CornerSceneShearsStablyWithClosedLedger) {
  const CornerScene corner = GetParam();
  SceneParams scene;
  scene.kstar = corner.kstar;
  scene.volume_fraction = corner.volume_fraction;
  scene.restitution = corner.restitution;
  scene.friction = corner.friction;
  scene.box = {kMatrixBox, kMatrixBox, kMatrixBox};
  scene.steps_per_contact = 50;
  scene.seed = 11;

  MatrixRow row;
  row.scene = corner;
  row.overlap_limit = overlap_bound(corner);
  const auto start = std::chrono::steady_clock::now();
  Simulation sim(scene);
  row.packing_seconds = sim.packing_seconds();
  const std::size_t n = sim.particles().size();
  row.particles = n;
  ASSERT_EQ(n, particle_count(scene));

  // The state as shear starts, then every kMatrixSampleInterval of strain up to kMatrixStrain exactly.
  row.max_overlap = largest_overlap(sim.particles(), sim.box());
  ASSERT_TRUE(every_sample_value_is_finite(sim.measure()));
  const auto total_steps = static_cast<std::int64_t>(std::ceil(kMatrixStrain / (sim.dt() * sim.box().shear_rate)));
  const auto samples = static_cast<std::int64_t>(std::llround(kMatrixStrain / kMatrixSampleInterval));
  Sample last;
  for (std::int64_t k = 1; k <= samples; ++k) {
    last = sim.advance_and_sample(total_steps * k / samples - sim.steps());
    Particles& p = sim.particles();
    ASSERT_TRUE(every_sample_value_is_finite(last)) << "sample at strain " << sim.strain();
    ASSERT_TRUE(every_particle_array_is_finite(p)) << "strain " << sim.strain();
    ASSERT_EQ(p.size(), n);
    ASSERT_TRUE(every_particle_inside(p, sim.box())) << "strain " << sim.strain();
    ASSERT_TRUE(ids_are_a_permutation(p)) << "strain " << sim.strain();
    row.momentum = std::max(row.momentum, relative_peculiar_momentum(p));
    row.max_overlap = std::max(row.max_overlap, largest_overlap(p, sim.box()));
    row.ledger_worst = std::max(row.ledger_worst, ledger_open_fraction(last, sim.ledger()));
  }
  row.steps = sim.steps();
  const EnergyLedger& ledger = sim.ledger();
  const double scale = std::max(ledger.work_input, ledger.dissipated());
  row.ledger = std::abs(ledger_remainder(last, ledger)) / scale;
  row.shear_seconds = seconds_since(start) - row.packing_seconds;
  matrix_rows().push_back(row);
  print_matrix_header();
  print_matrix_row(row);

  EXPECT_GE(sim.strain(), kMatrixStrain);
  EXPECT_GT(scale, 0.0);
  // Round-off: ~1e-13 measured after 60,000 steps at K* = 1e6.
  EXPECT_LT(row.momentum, 1e-10);
  EXPECT_LT(row.max_overlap, row.overlap_limit);
  EXPECT_LT(row.ledger, 0.01);
  // At no sample would run_simulation's instability check have stopped this run.
  EXPECT_LT(row.ledger_worst, kHealthyLedgerFraction);
}

std::vector<CornerScene> corner_scenes() {
  std::vector<CornerScene> scenes;
  for (double kstar : {1e2, 1e6})
    for (double c : {0.40, 0.65})
      for (double e : {0.1, 1.0})
        for (double mu : {0.0, 0.75}) scenes.push_back({kstar, c, e, mu});
  return scenes;
}

std::string corner_name(const testing::TestParamInfo<CornerScene>& info) {
  const CornerScene& s = info.param;
  auto digits = [](double v) { return std::to_string(std::lround(100 * v)); };
  return std::string(s.kstar < 1e4 ? "Kstar1e2" : "Kstar1e6") + "_C" + digits(s.volume_fraction) + "_e" +
         digits(s.restitution) + "_mu" + digits(s.friction);
}

INSTANTIATE_TEST_SUITE_P(, HardCasesMatrix, testing::ValuesIn(corner_scenes()), corner_name);

// ---- 2. Large strain ----

// A small soft scene, so that a large strain costs few steps: K* = 1e2 and n_dt = 20 give about 124 steps per
// unit strain, 61 particles in a 4 D box at C = 0.5. Shears it to `strain` with `checks` stops, and at each
// stop checks the state, that every contact found by brute force over all images is in the Verlet list, and
// that the Lees-Edwards offset is in [0, a) and equals fmod(strain * b, a): accumulated without the modulo, the
// offset would reach 4e4 D by strain 1e4, and each of its 1.2 million additions would round at ~4e-12 D.
void check_large_strain(double strain, int checks) {
  SceneParams scene;
  scene.volume_fraction = 0.5;
  scene.kstar = 1e2;
  scene.restitution = 0.7;
  scene.friction = 0.5;
  scene.box = {4.0, 4.0, 4.0};
  scene.steps_per_contact = 20;
  scene.seed = 5;
  const auto start = std::chrono::steady_clock::now();
  Simulation sim(scene);
  const std::size_t n = sim.particles().size();
  const auto total_steps = static_cast<std::int64_t>(std::ceil(strain / (sim.dt() * sim.box().shear_rate)));
  double worst_offset_error = 0.0;
  std::size_t contacts_checked = 0;
  for (int k = 1; k <= checks; ++k) {
    sim.advance(total_steps * k / checks - sim.steps());
    Particles& p = sim.particles();
    const LeesEdwardsBox& box = sim.box();
    ASSERT_TRUE(every_particle_array_is_finite(p)) << "strain " << sim.strain();
    ASSERT_EQ(p.size(), n);
    ASSERT_TRUE(every_particle_inside(p, box)) << "strain " << sim.strain();
    ASSERT_TRUE(ids_are_a_permutation(p)) << "strain " << sim.strain();
    EXPECT_LT(relative_peculiar_momentum(p), 1e-10) << "strain " << sim.strain();

    const IdPairs contacts = brute_force_contacts(p, box);
    const IdPairs listed = listed_pairs(p, sim.neighbors());
    EXPECT_FALSE(contacts.empty()) << "strain " << sim.strain();
    for (const auto& pair : contacts)
      EXPECT_TRUE(listed.count(pair)) << "contact " << pair.first << "-" << pair.second
                                      << " is not in the Verlet list at strain " << sim.strain();
    contacts_checked += contacts.size();

    ASSERT_GE(box.offset, 0.0);
    ASSERT_LT(box.offset, box.a);
    const double expected = std::fmod(sim.strain() * box.shear_rate * box.b, box.a);
    double error = std::abs(box.offset - expected);
    error = std::min(error, box.a - error);  // 0 and a are the same offset
    worst_offset_error = std::max(worst_offset_error, error / box.a);
  }
  EXPECT_GE(sim.strain(), strain);
  EXPECT_LT(worst_offset_error, 1e-9);
  const Sample end = sim.measure();
  ASSERT_TRUE(every_sample_value_is_finite(end));
  const double ledger = std::abs(ledger_remainder(end, sim.ledger())) / sim.ledger().work_input;
  std::printf("large strain: N = %zu sheared to strain %.0f in %lld steps (%.1f s), %zu contacts checked against "
              "brute force at %d stops, offset off fmod(strain b, a) by at most %.1e a, ledger remainder %.1e of "
              "the work input\n",
              n, sim.strain(), static_cast<long long>(sim.steps()), seconds_since(start), contacts_checked, checks,
              worst_offset_error, ledger);
  // Over a million steps the ledger still closes (measured 0.2%).
  EXPECT_LT(ledger, 0.01);
}

TEST(HardCases, LargeStrainKeepsEveryContactListedAndTheOffsetExact) { check_large_strain(1e4, 20); }

// ---- 3. The smallest time-step resolution ----

TEST(HardCases, StudyRefusesStepsPerContactBelowTheMinimumAndNamesIt) {
  const std::string minimum = std::to_string(kMinStepsPerContact);
  const StudyParseResult too_coarse =
      parse_study({{"name", "coarse"}, {"base", {{"n_dt", kMinStepsPerContact - 1}}}});
  EXPECT_FALSE(too_coarse.study);
  ASSERT_EQ(too_coarse.errors.size(), 1u);
  EXPECT_EQ(too_coarse.errors[0].path, "/base/n_dt");
  EXPECT_NE(too_coarse.errors[0].message.find(minimum), std::string::npos) << too_coarse.errors[0].to_string();
  // The same in a grid, and the minimum itself is accepted.
  const StudyParseResult gridded =
      parse_study({{"name", "coarse"}, {"grids", {{{"n_dt", {kMinStepsPerContact, kMinStepsPerContact - 1}}}}}});
  ASSERT_EQ(gridded.errors.size(), 1u);
  EXPECT_NE(gridded.errors[0].message.find(minimum), std::string::npos) << gridded.errors[0].to_string();
  const StudyParseResult at_minimum = parse_study({{"name", "fine"}, {"base", {{"n_dt", kMinStepsPerContact}}}});
  EXPECT_TRUE(at_minimum.study) << (at_minimum.errors.empty() ? "" : at_minimum.errors[0].to_string());
}

struct RestitutionOverPhases {
  double mean = 0.0;   // over the onset phases
  double worst = 0.0;  // largest |e_eff - e| / e
};

// Head-on collision of two mean-size frictionless spheres (K* = 1e4, no shear) at unit approach speed, started
// at 16 phases of the contact's onset within a time step: the dashpot force jumps where the contact begins and
// ends, so where those fall on the step grid changes the rebound at first order in dt.
RestitutionOverPhases head_on_restitution(double e, int n_dt) {
  SceneParams scene;
  scene.kstar = 1e4;
  scene.restitution = e;
  scene.friction = 0.0;
  scene.steps_per_contact = n_dt;
  scene.box = {10.0, 10.0, 10.0};
  const double dt = SceneConstants::of(scene).contact.dt;
  RestitutionOverPhases out;
  const int phases = 16;
  for (int phase = 0; phase < phases; ++phase) {
    const double gap = 1e-9 + dt * (phase + 0.5) / phases;  // closes at speed 1
    Particles p;
    p.resize(2);
    p.radius = {0.5, 0.5};
    p.x = {4.5 - 0.5 * gap, 5.5 + 0.5 * gap};
    p.y = {5.0, 5.0};
    p.z = {5.0, 5.0};
    p.ux = {0.5, -0.5};
    Simulation sim(scene, std::move(p), 0.0);
    const Particles& q = sim.particles();
    auto approach_speed = [&] {
      const std::size_t a = q.id[0] == 0 ? 0 : 1;
      return q.ux[a] - q.ux[1 - a];
    };
    const double before = approach_speed();
    bool touched = false;
    for (int step = 0; step < 100 * n_dt; ++step) {
      sim.advance(1);
      const bool touching = std::abs(q.x[1] - q.x[0]) < q.radius[0] + q.radius[1];
      if (touched && !touching) break;
      touched = touched || touching;
    }
    const double restitution = -approach_speed() / before;
    out.mean += restitution / phases;
    out.worst = std::max(out.worst, std::abs(restitution - e) / e);
  }
  return out;
}

// |E(t) - E(0) - (work input - dissipated)| / max(work input, dissipated) after shearing a scene to `strain`.
double sheared_ledger_error(SceneParams scene, double strain) {
  Simulation sim(scene);
  const Sample end = sim.advance_and_sample(std::llround(strain * sim.steps_per_unit_strain()));
  const EnergyLedger& ledger = sim.ledger();
  return std::abs(ledger_remainder(end, ledger)) / std::max(ledger.work_input, ledger.dissipated());
}

// A dense (C = 0.6) elastic frictionless scene without shear, with random velocities: nothing puts energy in
// or takes it out, so E must stay constant. Returns the largest |E - E(0)| / E(0) over 400 contact times
// (20 checks), or infinity if E stops being finite.
double dense_elastic_energy_drift(int n_dt) {
  SceneParams scene;
  scene.volume_fraction = 0.6;
  scene.box = {5.0, 5.0, 5.0};
  scene.steps_per_contact = n_dt;
  scene.seed = 3;
  Simulation sim = testing_support::elastic_gas(scene, 5);
  const double initial = sim.ledger().initial_energy;
  double worst = 0.0;
  for (int check = 0; check < 20; ++check) {
    const double energy = sim.advance_and_sample(20 * n_dt)[Quantity::E];
    if (!std::isfinite(energy)) return INFINITY;
    worst = std::max(worst, std::abs(energy - initial) / initial);
  }
  return worst;
}

SceneParams reference_scene_at(int n_dt) {
  SceneParams scene;  // the paper's reference state: C = 0.6, K* = 1e4, e = 0.7, mu = 0.5
  scene.box = {5.0, 5.0, 5.0};
  scene.steps_per_contact = n_dt;
  scene.seed = 3;
  return scene;
}

// What n_dt = kMinStepsPerContact (20) still gets right, measured: the phase-mean head-on restitution is off by
// -1.0% at e = 0.5, -0.5% at e = 0.7 and 0.0% at e = 1 (worst phases 1.0%, 0.6%, 0.02%); the reference state
// sheared to strain 2 closes its ledger to 0.05% of the work input; a dense elastic scene keeps its energy to 0.3%.
// (At n_dt = 10, the minimum before, these were -4.1%, -1.6%, 0.2%, 3.3%, and strongly damped scenes failed:
// see the two tests below, which were written as reproducers at n_dt = 10.)
TEST(HardCases, AtTheMinimumStepsPerContactRestitutionAndLedgerHold) {
  for (double e : {0.5, 0.7, 1.0}) {
    const RestitutionOverPhases r = head_on_restitution(e, kMinStepsPerContact);
    std::printf("n_dt = %d, e = %.1f: head-on restitution %.4f over 16 onset phases (%+.2f%%), worst phase off by "
                "%.2f%%\n", kMinStepsPerContact, e, r.mean, 100.0 * (r.mean - e) / e, 100.0 * r.worst);
    EXPECT_NEAR(r.mean, e, 0.05 * e) << "e = " << e;
  }
  const double ledger = sheared_ledger_error(reference_scene_at(kMinStepsPerContact), 2.0);
  const double drift = dense_elastic_energy_drift(kMinStepsPerContact);
  std::printf("n_dt = %d: reference state sheared to strain 2, ledger remainder %.2f%% of the work input; dense "
              "elastic scene, largest energy drift %.2f%%\n", kMinStepsPerContact, 100.0 * ledger, 100.0 * drift);
  EXPECT_LT(ledger, 0.03);
  EXPECT_LT(drift, 0.05);
}

// Strongly damped scenes at the minimum n_dt, which they set (docs/model.md, "The stability thresholds"):
// 1. The phase-mean head-on restitution at e = 0.1.
TEST(HardCases, StronglyDampedCollisionKeepsItsRestitutionAtTheMinimumSteps) {
  const RestitutionOverPhases r = head_on_restitution(0.1, kMinStepsPerContact);
  EXPECT_NEAR(r.mean, 0.1, 0.05 * 0.1);
}

// 2. A dense strongly damped flow (C = 0.6, e = 0.1, mu = 0, K* = 1e4): the dashpot's predicted velocity
//    u(t + dt/2) + (dt/2) a(t) carries an unstable mode, alternating from step to step, once the damping rate
//    summed over a particle's contacts times dt exceeds about 1; the ledger then opens.
TEST(HardCases, DenseStronglyDampedSceneKeepsItsLedgerAtTheMinimumSteps) {
  SceneParams scene = reference_scene_at(kMinStepsPerContact);
  scene.restitution = 0.1;
  scene.friction = 0.0;
  EXPECT_LT(sheared_ledger_error(scene, 2.0), 0.03);
}

// Velocity Verlet is stable only for omega dt < 2 in every mode. One contact has omega dt = pi / n_dt, but a dense
// packing's stiffest modes are a few times faster than one pair's: at n_dt = 3 they are unstable. Measured: the
// dense elastic scene's energy grows 80- to 180-fold within 400 contact times (packing seeds 1-8; 23-45% at
// n_dt = 5), and the sheared reference state's ledger is off by about its whole work input.
TEST(HardCases, FarBelowTheMinimumStepsPerContactADenseElasticSceneGainsEnergy) {
  const double drift = dense_elastic_energy_drift(3);
  const double ledger = sheared_ledger_error(reference_scene_at(3), 2.0);
  std::printf("n_dt = 3: dense elastic scene, largest energy drift %.3g%% (at n_dt = %d: %.2f%%); reference state "
              "sheared to strain 2, ledger remainder %.0f%%\n", 100.0 * drift, kMinStepsPerContact,
              100.0 * dense_elastic_energy_drift(kMinStepsPerContact), 100.0 * ledger);
  EXPECT_GT(drift, 0.10);
  EXPECT_GT(ledger, 0.10);
}

// A run whose time step is too large goes unstable; run_simulation stops it at the sample where the energy
// ledger opens, stores the reason and the step, long before the maximum strain (n_dt = 3 bypasses the study
// file's refusal of n_dt < 20, as a scene that is stiffer than its parameters say would). At the minimum n_dt
// the strongly damped dense flow, the hardest scene for the ledger, is not flagged.
TEST(HardCases, AnUnstableRunStopsAsFailedWithTheReasonAndTheStep) {
  RunSpec unstable;
  unstable.scene = reference_scene_at(3);
  unstable.steady.max_strain = 20.0;
  const RunOutcome failed = run_simulation(unstable);
  std::printf("n_dt = 3: %s\n", failed.error.c_str());
  EXPECT_EQ(failed.end, RunEnd::failed);
  EXPECT_NE(failed.error.find("energy ledger"), std::string::npos) << failed.error;
  EXPECT_NE(failed.error.find(fmt::format("at step {}", failed.steps)), std::string::npos) << failed.error;
  EXPECT_GT(failed.steps, 0);
  EXPECT_LT(failed.strain, 0.5 * unstable.steady.max_strain);

  RunSpec damped;
  damped.scene = reference_scene_at(kMinStepsPerContact);
  damped.scene.restitution = 0.1;
  damped.scene.friction = 0.0;
  RunControl control;
  control.fixed_strain = 2.0;
  const RunOutcome healthy = run_simulation(damped, control);
  EXPECT_EQ(healthy.end, RunEnd::fixed_strain) << healthy.error;
}

}  // namespace
}  // namespace shearstudy
