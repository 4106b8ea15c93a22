// The integrator, sampling and checkpoints of one DEM simulation. See simulation.h for the equations.
#include "sim/simulation.h"

#include <chrono>
#include <cmath>
#include <cstddef>
#include <cstring>
#include <limits>
#include <numbers>
#include <stdexcept>
#include <string_view>

#include <fmt/format.h>

#include "sim/packing.h"

namespace shearstudy {

SceneConstants SceneConstants::of(const SceneParams& scene) {
  SceneConstants c;
  c.contact.kn = scene.kstar;
  c.contact.ks = scene.stiffness_ratio * scene.kstar;
  c.contact.friction = scene.friction;
  c.contact.kr = c.contact.ks;
  c.contact.rolling_friction = scene.rolling_friction;
  const double log_e = std::log(scene.restitution);
  c.contact.zeta = scene.restitution < 1.0 ? -log_e / std::sqrt(std::numbers::pi * std::numbers::pi + log_e * log_e)
                                           : 0.0;
  // Two mean-size particles (d = D = 1, rho = 1): m_eff = m / 2 = pi / 12.
  const double effective_mass = std::numbers::pi / 12.0;
  c.mean_pair_contact_time = std::numbers::pi / (std::sqrt(c.contact.kn / effective_mass) *
                                                 std::sqrt(1.0 - c.contact.zeta * c.contact.zeta));
  c.contact.dt = c.mean_pair_contact_time / scene.steps_per_contact;
  return c;
}

Simulation::Simulation(const SceneParams& scene) : scene_(scene) {
  const auto start = std::chrono::steady_clock::now();
  PackingResult packed = build_packing(scene);
  packing_seconds_ = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  packing_ = packed.report;
  *this = Simulation(scene, std::move(packed.particles), 1.0);
  packing_ = packed.report;
  packing_seconds_ = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
}

Simulation::Simulation(const SceneParams& scene, Particles particles, double shear_rate)
    : scene_(scene), constants_(SceneConstants::of(scene)), effects_(Effects::of(scene)),
      particles_(std::move(particles)) {
  box_.a = scene.box[0];
  box_.b = scene.box[1];
  box_.c = scene.box[2];
  box_.shear_rate = shear_rate;
  if (particles_.id.size() != particles_.size()) {
    particles_.id.resize(particles_.size());
    for (std::size_t i = 0; i < particles_.size(); ++i) particles_.id[i] = static_cast<std::uint32_t>(i);
  }
  for (std::size_t i = 0; i < particles_.size(); ++i) {
    const double d = 2.0 * particles_.radius[i];
    particles_.mass[i] = std::numbers::pi * d * d * d / 6.0;
    particles_.inv_mass[i] = 1.0 / particles_.mass[i];
    particles_.inv_inertia[i] = 1.0 / (particles_.mass[i] * d * d / 10.0);
    box_.wrap(particles_.x[i], particles_.y[i], particles_.z[i]);
  }
  packing_.particles = particles_.size();
  rebuild_neighbors();
  initialise_forces();
}

void Simulation::rebuild_neighbors() {
  neighbors_.build(particles_, box_, effects_.friction, effects_.dashpot, constants_.contact.kn,
                   constants_.contact.zeta, effects_.contact_time, effects_.rolling);
  largest_drift_ = 0.0;
  second_drift_ = 0.0;
}

// Forces at t = 0 with the velocities themselves as the prediction, and the ledger's starting point.
void Simulation::initialise_forces() {
  Particles& p = particles_;
  p.predicted_ux = p.ux;
  p.predicted_uy = p.uy;
  p.predicted_uz = p.uz;
  for (auto* f : {&p.fx, &p.fy, &p.fz, &p.tx, &p.ty, &p.tz}) std::fill(f->begin(), f->end(), 0.0);
  ContactConstants no_step = constants_.contact;
  no_step.dt = 0.0;
  const Sample s = with_contact_model(effects_, [&](auto model) {
    using Model = decltype(model);
    const ContactSums sums = compute_contact_forces<Model, true>(p, neighbors_, box_, no_step);
    return make_sample<Model>(sums);
  });
  ledger_ = EnergyLedger{};
  ledger_.initial_energy = s[Quantity::E];
  last_power_ = s[Quantity::W];
  last_collision_rate_ = s[Quantity::Gamma_c];
}

void Simulation::use_general_kernel() {
  effects_ = Effects{true, true, false, true};
  rebuild_neighbors();
  initialise_forces();
}

std::int64_t Simulation::steps_per_unit_strain() const {
  return std::llround(1.0 / (dt() * box_.shear_rate));
}

// One pass over the particles: the second half kick of the step before (when finish_previous; its kinetic power
// is returned for the ledger), then the first half kick of this step, the prediction for the dashpot, the drift
// and the wrap. Fusing the two kicks, which use the same forces, halves the passes over the particle arrays: in a
// large box those arrays live in main memory and the passes cost more than the contact loop.
// The kick solves du'/dt = a - gammadot u'_y x_hat exactly for a constant a; the drift integrates the mean flow
// at the mid-point height. It also finds the two largest peculiar displacements since the list was built: no
// pair's separation can have changed by more than their sum.
template <class Model, bool FinishPrevious>
double Simulation::kick_and_drift() {
  Particles& p = particles_;
  const std::size_t n = p.size();
  const double dt = constants_.contact.dt;
  const double h = 0.5 * dt;
  const double gd = box_.shear_rate;
  const LeesEdwardsBox box = box_;
  double* __restrict x = p.x.data();
  double* __restrict y = p.y.data();
  double* __restrict z = p.z.data();
  double* __restrict ux = p.ux.data();
  double* __restrict uy = p.uy.data();
  double* __restrict uz = p.uz.data();
  double* __restrict wx = p.wx.data();
  double* __restrict wy = p.wy.data();
  double* __restrict wz = p.wz.data();
  double* __restrict fx = p.fx.data();
  double* __restrict fy = p.fy.data();
  double* __restrict fz = p.fz.data();
  double* __restrict tx = p.tx.data();
  double* __restrict ty = p.ty.data();
  double* __restrict tz = p.tz.data();
  double* __restrict predicted_ux = p.predicted_ux.data();
  double* __restrict predicted_uy = p.predicted_uy.data();
  double* __restrict predicted_uz = p.predicted_uz.data();
  double* __restrict drift_x = p.drift_x.data();
  double* __restrict drift_y = p.drift_y.data();
  double* __restrict drift_z = p.drift_z.data();
  const double* __restrict mass = p.mass.data();
  const double* __restrict inv_mass = p.inv_mass.data();
  const double* __restrict inv_inertia = p.inv_inertia.data();
  double streaming = 0.0;
  double largest2 = largest_drift_ * largest_drift_, second2 = second_drift_ * second_drift_;
  for (std::size_t i = 0; i < n; ++i) {
    const double ax = fx[i] * inv_mass[i], ay = fy[i] * inv_mass[i], az = fz[i] * inv_mass[i];
    double vx = ux[i], vy = uy[i], vz = uz[i];
    if constexpr (FinishPrevious) {
      const double full_x = vx + h * (ax - gd * (vy + ay * (0.5 * h)));
      vy += h * ay;
      vz += h * az;
      vx = full_x;
      streaming += mass[i] * vx * vy;
    }
    const double half_x = vx + h * (ax - gd * (vy + ay * (0.5 * h)));
    const double half_y = vy + h * ay;
    const double half_z = vz + h * az;
    if constexpr (Model::needs_dashpot) {
      predicted_ux[i] = half_x + h * (ax - gd * (half_y + ay * (0.5 * h)));
      predicted_uy[i] = half_y + h * ay;
      predicted_uz[i] = half_z + h * az;
    }
    ux[i] = half_x;
    uy[i] = half_y;
    uz[i] = half_z;
    x[i] += dt * (half_x + gd * (y[i] + h * half_y));
    y[i] += dt * half_y;
    z[i] += dt * half_z;
    box.wrap(x[i], y[i], z[i]);
    const double ddx = drift_x[i] + dt * half_x, ddy = drift_y[i] + dt * half_y, ddz = drift_z[i] + dt * half_z;
    drift_x[i] = ddx;
    drift_y[i] = ddy;
    drift_z[i] = ddz;
    const double d2 = ddx * ddx + ddy * ddy + ddz * ddz;
    if (d2 > second2) {
      second2 = std::min(d2, largest2);
      largest2 = std::max(d2, largest2);
    }
    fx[i] = 0.0;
    fy[i] = 0.0;
    fz[i] = 0.0;
    if constexpr (Model::needs_spin) {
      // Two half kicks with the same torque: the second alone when the step before is already finished.
      const double kick = (FinishPrevious ? 2.0 : 1.0) * h;
      wx[i] += kick * tx[i] * inv_inertia[i];
      wy[i] += kick * ty[i] * inv_inertia[i];
      wz[i] += kick * tz[i] * inv_inertia[i];
      tx[i] = 0.0;
      ty[i] = 0.0;
      tz[i] = 0.0;
    }
  }
  largest_drift_ = std::sqrt(largest2);
  second_drift_ = std::sqrt(second2);
  return streaming;
}

// The second half kick of the last step alone, so that velocities and spins are at the full step between calls
// (samples and checkpoints see them there). Returns the kinetic part of the power, sum m u'_x u'_y.
template <class Model>
double Simulation::final_kick() {
  Particles& p = particles_;
  const std::size_t n = p.size();
  const double h = 0.5 * constants_.contact.dt;
  const double gd = box_.shear_rate;
  double streaming = 0.0;
  for (std::size_t i = 0; i < n; ++i) {
    const double ax = p.fx[i] * p.inv_mass[i], ay = p.fy[i] * p.inv_mass[i], az = p.fz[i] * p.inv_mass[i];
    const double ux = p.ux[i] + h * (ax - gd * (p.uy[i] + ay * (0.5 * h)));
    const double uy = p.uy[i] + h * ay;
    p.ux[i] = ux;
    p.uy[i] = uy;
    p.uz[i] += h * az;
    streaming += p.mass[i] * ux * uy;
    if constexpr (Model::needs_spin) {
      p.wx[i] += h * p.tx[i] * p.inv_inertia[i];
      p.wy[i] += h * p.ty[i] * p.inv_inertia[i];
      p.wz[i] += h * p.tz[i] * p.inv_inertia[i];
    }
  }
  return streaming;
}

// Books a finished step in the ledger: its power and dissipation, from the contact sums of its force evaluation
// and the kinetic power at its end.
void Simulation::close_step(const ContactSums& sums, double streaming) {
  const double h = 0.5 * constants_.contact.dt;
  const double inv_volume = 1.0 / box_.volume();
  const double power = box_.shear_rate * (sums.power_contact - streaming) * inv_volume;
  const double collision_rate = sums.collision_dissipation_rate * inv_volume;
  ledger_.work_input += h * (last_power_ + power);
  ledger_.dissipated_collision += h * (last_collision_rate_ + collision_rate);
  ledger_.dissipated_friction += sums.friction_dissipation * inv_volume;
  ledger_.dissipated_rolling += sums.rolling_dissipation * inv_volume;
  last_power_ = power;
  last_collision_rate_ = collision_rate;
  ++steps_;
}

// One step up to its force evaluation: (the end of the step before,) the kicks and drift, a rebuild when the
// list may miss a contact, and the forces. The second half kick is left to the next step or to final_kick().
template <class Model, bool SampleNow, bool FinishPrevious>
void Simulation::step(ContactSums& sums) {
  const double dt = constants_.contact.dt;
  box_.advance(dt);
  const double streaming = kick_and_drift<Model, FinishPrevious>();
  if constexpr (FinishPrevious) close_step(sums, streaming);
  neighbors_.time_since_build += dt;
  if (neighbors_.needs_rebuild(largest_drift_ + second_drift_, box_)) rebuild_neighbors();

  sums = compute_contact_forces<Model, SampleNow>(particles_, neighbors_, box_, constants_.contact,
                                                  static_cast<double>(steps_ + 1) * dt);
  if constexpr (Model::needs_contact_time) {
    ended_contacts_ += sums.ended_contacts;
    ended_contact_time_ += sums.ended_contact_time;
  }
}

template <class Model>
Sample Simulation::make_sample(const ContactSums& sums) const {
  const Particles& p = particles_;
  const double inv_volume = 1.0 / box_.volume();
  double kinetic[3][3] = {};  // sum m u'_a u'_b
  double translational = 0.0, rotational = 0.0;
  for (std::size_t i = 0; i < p.size(); ++i) {
    const double u[3] = {p.ux[i], p.uy[i], p.uz[i]};
    for (int a = 0; a < 3; ++a)
      for (int b = a; b < 3; ++b) kinetic[a][b] += p.mass[i] * u[a] * u[b];
    if constexpr (Model::needs_spin)
      rotational += 0.5 * (p.wx[i] * p.wx[i] + p.wy[i] * p.wy[i] + p.wz[i] * p.wz[i]) / p.inv_inertia[i];
  }
  for (int a = 0; a < 3; ++a)
    for (int b = 0; b < a; ++b) kinetic[a][b] = kinetic[b][a];  // symmetric by definition, so exactly
  translational = 0.5 * (kinetic[0][0] + kinetic[1][1] + kinetic[2][2]);

  Sample s;
  s.strain = strain();
  // Normal components positive in compression (-Cauchy), shear components the Cauchy shear stress.
  auto set_stress = [&](Quantity total, Quantity contact, Quantity kinetic_part, int a, int b) {
    const double sign = a == b ? 1.0 : -1.0;
    s[contact] = sign * sums.stress[a][b] * inv_volume;
    s[kinetic_part] = sign * kinetic[a][b] * inv_volume;
    s[total] = s[contact] + s[kinetic_part];
  };
  using Q = Quantity;
  set_stress(Q::sigma_xx, Q::sigma_xx_contact, Q::sigma_xx_kinetic, 0, 0);
  set_stress(Q::sigma_yy, Q::sigma_yy_contact, Q::sigma_yy_kinetic, 1, 1);
  set_stress(Q::sigma_zz, Q::sigma_zz_contact, Q::sigma_zz_kinetic, 2, 2);
  set_stress(Q::sigma_xy, Q::sigma_xy_contact, Q::sigma_xy_kinetic, 0, 1);
  set_stress(Q::sigma_yx, Q::sigma_yx_contact, Q::sigma_yx_kinetic, 1, 0);
  set_stress(Q::sigma_xz, Q::sigma_xz_contact, Q::sigma_xz_kinetic, 0, 2);
  set_stress(Q::sigma_yz, Q::sigma_yz_contact, Q::sigma_yz_kinetic, 1, 2);
  s[Q::T_t] = translational * inv_volume;
  s[Q::T_r] = rotational * inv_volume;
  s[Q::T] = s[Q::T_t] + s[Q::T_r];
  s[Q::P_n] = sums.normal_elastic_energy * inv_volume;
  s[Q::P_s] = sums.tangential_elastic_energy * inv_volume;
  s[Q::P_r] = sums.rolling_elastic_energy * inv_volume;
  s[Q::P] = s[Q::P_n] + s[Q::P_s] + s[Q::P_r];
  s[Q::E] = s[Q::T] + s[Q::P];
  s[Q::Gamma_c] = sums.collision_dissipation_rate * inv_volume;
  const double dt = constants_.contact.dt;
  s[Q::Gamma_f] = dt > 0.0 ? sums.friction_dissipation * inv_volume / dt : 0.0;
  s[Q::Gamma_r] = dt > 0.0 ? sums.rolling_dissipation * inv_volume / dt : 0.0;
  s[Q::Gamma] = s[Q::Gamma_c] + s[Q::Gamma_f] + s[Q::Gamma_r];
  s[Q::W] = box_.shear_rate * s[Q::sigma_yx];
  s[Q::coordination] = p.size() ? 2.0 * static_cast<double>(sums.contacts) / static_cast<double>(p.size()) : 0.0;
  s[Q::sliding_fraction] =
      sums.contacts ? static_cast<double>(sums.sliding_contacts) / static_cast<double>(sums.contacts) : 0.0;
  s[Q::mu_eff] = s[Q::sigma_yy] != 0.0 ? s[Q::sigma_xy] / s[Q::sigma_yy] : 0.0;
  // Mean duration of the contacts that ended since the last sample, over t_c; NaN when not measured or none did.
  s[Q::contact_time_number] =
      Model::needs_contact_time && ended_contacts_ > 0
          ? ended_contact_time_ / static_cast<double>(ended_contacts_) / constants_.mean_pair_contact_time
          : std::numeric_limits<double>::quiet_NaN();
  return s;
}

template <class Model>
Sample Simulation::advance_with(std::int64_t steps, bool sample) {
  if (steps <= 0) return measure();
  ContactSums sums;
  // The first step starts from full-step velocities; every later one first finishes the step before.
  if (steps == 1 && sample) {
    step<Model, true, false>(sums);
  } else {
    step<Model, false, false>(sums);
    for (std::int64_t k = 1; k + 1 < steps; ++k) step<Model, false, true>(sums);
    if (steps > 1) {
      if (sample) step<Model, true, true>(sums);
      else step<Model, false, true>(sums);
    }
  }
  close_step(sums, final_kick<Model>());
  if (!sample) return Sample{};
  const Sample s = make_sample<Model>(sums);
  ended_contacts_ = 0;
  ended_contact_time_ = 0.0;
  return s;
}

// Every instantiation of the kernel, generated from the list of effects: the dispatch reaches each of them and
// tests call them by name. Kept (gnu::used) so that each is emitted out of line whatever the inliner decides.
template <std::size_t... Index>
constexpr auto every_advance_with(std::index_sequence<Index...>) {
  return std::tuple{&Simulation::advance_with<ContactModelAt<Index>>...};
}
[[gnu::used]] const auto kEveryAdvanceWith = every_advance_with(std::make_index_sequence<kContactModelCount>{});

void Simulation::advance(std::int64_t steps) {
  with_contact_model(effects_, [&](auto model) { advance_with<decltype(model)>(steps, false); });
}

Sample Simulation::advance_and_sample(std::int64_t steps) {
  return with_contact_model(effects_, [&](auto model) { return advance_with<decltype(model)>(steps, true); });
}

Sample Simulation::measure() {
  // Evaluate the contact sums on copies with a zero step, so no spring moves and the state is untouched.
  Particles p = particles_;
  NeighborList list = neighbors_;
  p.predicted_ux = p.ux;
  p.predicted_uy = p.uy;
  p.predicted_uz = p.uz;
  for (auto* f : {&p.fx, &p.fy, &p.fz, &p.tx, &p.ty, &p.tz}) std::fill(f->begin(), f->end(), 0.0);
  ContactConstants no_step = constants_.contact;
  no_step.dt = 0.0;
  return with_contact_model(effects_, [&](auto model) {
    using Model = decltype(model);
    const ContactSums sums = compute_contact_forces<Model, true>(p, list, box_, no_step);
    Sample s = make_sample<Model>(sums);
    return s;
  });
}

// ---- Checkpoints: a flat binary image of every field that the future of the run depends on. ----

namespace {

constexpr char kStateMagic[8] = {'S', 'H', 'S', 'T', 'A', 'T', 'E', '1'};

// What a restore checks of a field beyond its bytes (bools are always checked to be 0 or 1).
enum class StateCheck {
  none,        // checked by check_restored_state() itself, or any value is valid
  finite,      // a finite double
  count,       // a non-negative count
  pair_array,  // a per-pair array, finite: as long as the list when its effect is on, else as long or empty
};

template <class T>
struct StateField {
  std::string_view name;
  T* value;
  StateCheck check = StateCheck::none;
  bool used = true;  // for a per-pair array: whether the scene's effects use it
};
template <class T>
StateField(std::string_view, T*, StateCheck = StateCheck::none, bool = true) -> StateField<T>;

class Writer {
 public:
  template <class T>
  void put(const T& value) {
    static_assert(std::is_trivially_copyable_v<T>);
    bytes_.append(reinterpret_cast<const char*>(&value), sizeof(T));
  }
  template <class T, class Allocator>
  void put(const std::vector<T, Allocator>& v) {
    put<std::uint64_t>(v.size());
    bytes_.append(reinterpret_cast<const char*>(v.data()), v.size() * sizeof(T));
  }
  void put(const PackingReport& packing) {
    // PackingReport has padding bytes (after `jammed`): write a copy whose padding is zero, so that a
    // checkpoint's bytes depend only on the state.
    PackingReport report;
    std::memset(static_cast<void*>(&report), 0, sizeof report);
    report.particles = packing.particles;
    report.volume_fraction = packing.volume_fraction;
    report.max_overlap = packing.max_overlap;
    report.mean_overlap = packing.mean_overlap;
    report.coordination = packing.coordination;
    report.jammed = packing.jammed;
    report.iterations = packing.iterations;
    put<PackingReport>(report);
  }
  void put(const Particles& particles) {
    for (const ParticleArray* v : const_cast<Particles&>(particles).arrays()) put(*v);
  }
  template <class T>
  void put(const StateField<T>& field) {
    put(*field.value);
  }
  std::string take() { return std::move(bytes_); }

 private:
  std::string bytes_;
};

class Reader {
 public:
  explicit Reader(const std::string& bytes) : bytes_(bytes) {}
  template <class T>
  void get(T& value) {
    static_assert(std::is_trivially_copyable_v<T>);
    // A bool is one byte that must be 0 or 1: any other byte would make a bool with no valid value.
    if constexpr (std::is_same_v<T, bool>) {
      std::uint8_t byte;
      get(byte);
      if (byte > 1) throw std::runtime_error(fmt::format("checkpoint holds {} where a flag (0 or 1) belongs", byte));
      value = byte == 1;
    } else {
      need(1, sizeof(T));
      std::memcpy(static_cast<void*>(&value), bytes_.data() + at_, sizeof(T));
      at_ += sizeof(T);
    }
  }
  template <class T, class Allocator>
  void get(std::vector<T, Allocator>& v) {
    std::uint64_t n;
    get(n);
    need(n, sizeof(T));
    v.resize(n);
    if (n > 0) std::memcpy(v.data(), bytes_.data() + at_, n * sizeof(T));
    at_ += n * sizeof(T);
  }
  void get(PackingReport& packing) {
    // Its `jammed` byte is checked before the bytes are used as a PackingReport (see get of a bool).
    std::array<std::byte, sizeof(PackingReport)> report;
    get(report);
    if (std::to_integer<unsigned>(report[offsetof(PackingReport, jammed)]) > 1)
      throw std::runtime_error("checkpoint holds a packing report whose jammed flag is neither 0 nor 1");
    std::memcpy(static_cast<void*>(&packing), report.data(), sizeof(PackingReport));
  }
  void get(Particles& particles) {
    for (ParticleArray* v : particles.arrays()) get(*v);
  }
  template <class T>
  void get(StateField<T>& field) {
    get(*field.value);
  }
  bool done() const { return at_ == bytes_.size(); }

 private:
  // Room for `count` values of `size` bytes, without overflow for any count a damaged checkpoint may hold.
  void need(std::uint64_t count, std::size_t size) const {
    if (count > (bytes_.size() - at_) / size) throw std::runtime_error("checkpoint is truncated");
  }
  const std::string& bytes_;
  std::size_t at_ = 0;
};

}  // namespace

template <class Self>
auto Simulation::state_fields(Self& self) {
  auto& n = self.neighbors_;
  const Effects e = self.effects_;
  const bool keeps_contacts = e.friction || e.contact_time || e.rolling;
  using enum StateCheck;
  auto scene = std::apply([](auto&... field) { return std::tuple{StateField{"the scene", &field}...}; },
                          self.scene_.fields());
  return std::tuple_cat(
      std::move(scene),
      std::tuple{StateField{"the box", &self.box_}, StateField{"the energy ledger", &self.ledger_},
                 StateField{"the packing report", &self.packing_}, StateField{"the step count", &self.steps_, count},
                 StateField{"the last power", &self.last_power_, finite},
                 StateField{"the last collision rate", &self.last_collision_rate_, finite},
                 StateField{"the largest drift", &self.largest_drift_},
                 StateField{"the second largest drift", &self.second_drift_}, StateField{"the skin", &n.skin},
                 StateField{"the time since the list was built", &n.time_since_build},
                 StateField{"the largest contact distance", &n.max_contact_distance},
                 StateField{"the build count", &n.builds, count}, StateField{"first", &n.first},
                 StateField{"second", &n.second},
                 StateField{"tangential_spring_x", &n.tangential_spring_x, pair_array, e.friction},
                 StateField{"tangential_spring_y", &n.tangential_spring_y, pair_array, e.friction},
                 StateField{"tangential_spring_z", &n.tangential_spring_z, pair_array, e.friction},
                 StateField{"in_contact", &n.in_contact, pair_array, keeps_contacts},
                 StateField{"contact_start", &n.contact_start, pair_array, e.contact_time},
                 StateField{"the ended contact count", &self.ended_contacts_, count},
                 StateField{"the ended contacts' time", &self.ended_contact_time_, finite},
                 StateField{"damping", &n.damping, pair_array, e.dashpot},
                 StateField{"rolling_spring_x", &n.rolling_spring_x, pair_array, e.rolling},
                 StateField{"rolling_spring_y", &n.rolling_spring_y, pair_array, e.rolling},
                 StateField{"rolling_spring_z", &n.rolling_spring_z, pair_array, e.rolling}},
      std::tuple{StateField{"the particle arrays", &self.particles_},
                 StateField{"the particle ids", &self.particles_.id}});
}

std::string Simulation::save_state() const {
  Writer w;
  w.put(kStateMagic);
  std::apply([&](const auto&... field) { (w.put(field), ...); }, state_fields(*this));
  return w.take();
}

Simulation Simulation::restore_state(const std::string& bytes) {
  Reader r(bytes);
  std::array<char, 8> magic;
  r.get(magic);
  if (std::memcmp(magic.data(), kStateMagic, 8) != 0) throw std::runtime_error("not a shearstudy checkpoint");
  Simulation s;
  // The scene comes first: its effects decide which per-pair arrays the rest must hold.
  std::apply([&](auto&... field) { (r.get(field), ...); }, s.scene_.fields());
  s.constants_ = SceneConstants::of(s.scene_);
  s.effects_ = Effects::of(s.scene_);
  auto fields = state_fields(s);
  constexpr std::size_t kSceneFields = std::tuple_size_v<decltype(s.scene_.fields())>;
  [&]<std::size_t... I>(std::index_sequence<I...>) {
    (r.get(std::get<kSceneFields + I>(fields)), ...);
  }(std::make_index_sequence<std::tuple_size_v<decltype(fields)> - kSceneFields>{});
  if (!r.done()) throw std::runtime_error("checkpoint has trailing bytes");
  s.check_restored_state();
  s.neighbors_.size_scratch(s.particles_.size());
  return s;
}

// What a restored state must satisfy before the kernel sees it: every value finite, the scene within the ranges
// the kernel's arithmetic needs (wider than a study file's; the diameters' width is not among them, as only the
// packing reads it and the radii are checked one by one), each particle inside the box, the derived masses
// those of its radius, pair indices in range and sorted, and every array of the length the list and the scene's
// effects give it. A damaged or foreign state fails one of these long before it could crash the kernel.
void Simulation::check_restored_state() const {
  auto fail = [](const std::string& what) { throw std::runtime_error("checkpoint state is inconsistent: " + what); };
  auto finite_in = [&](double value, double low, double high, std::string_view name) {
    if (!(std::isfinite(value) && value >= low && value <= high))
      fail(fmt::format("{} = {} is outside [{}, {}]", name, value, low, high));
  };
  constexpr double kHuge = std::numeric_limits<double>::max();
  const SceneParams& sc = scene_;
  finite_in(sc.volume_fraction, std::numeric_limits<double>::min(), 1.0, "the volume fraction");
  finite_in(sc.kstar, std::numeric_limits<double>::min(), kHuge, "K*");
  finite_in(sc.restitution, std::numeric_limits<double>::min(), 1.0, "the restitution");
  finite_in(sc.friction, 0.0, kHuge, "the friction");
  finite_in(sc.stiffness_ratio, std::numeric_limits<double>::min(), kHuge, "the stiffness ratio");
  if (sc.steps_per_contact < 1) fail(fmt::format("n_dt = {} is below 1", sc.steps_per_contact));
  finite_in(constants_.contact.dt, std::numeric_limits<double>::min(), kHuge, "the time step");
  const char* side_names[3] = {"a", "b", "c"};
  const double sides[3] = {box_.a, box_.b, box_.c};
  for (int k = 0; k < 3; ++k) {
    finite_in(sc.box[k], std::numeric_limits<double>::min(), kHuge, fmt::format("the box side {}", side_names[k]));
    if (sides[k] != sc.box[k])
      fail(fmt::format("the box side {} is {}, its scene's is {}", side_names[k], sides[k], sc.box[k]));
  }
  finite_in(box_.shear_rate, std::numeric_limits<double>::min(), kHuge, "the shear rate");
  if (!(std::isfinite(box_.offset) && box_.offset >= 0.0 && box_.offset < box_.a))
    fail(fmt::format("the Lees-Edwards offset {} is outside [0, {})", box_.offset, box_.a));

  for (double v : {ledger_.initial_energy, ledger_.work_input, ledger_.dissipated_collision,
                   ledger_.dissipated_friction, ledger_.dissipated_rolling})
    if (!std::isfinite(v)) fail("an energy-ledger value is not finite");
  for (double v : {packing_.volume_fraction, packing_.max_overlap, packing_.mean_overlap, packing_.coordination})
    if (!std::isfinite(v)) fail("a packing-report value is not finite");
  if (packing_.iterations < 0) fail("the packing's iteration count is negative");
  finite_in(largest_drift_, 0.0, kHuge, "the largest drift");
  finite_in(second_drift_, 0.0, largest_drift_, "the second largest drift");
  finite_in(neighbors_.time_since_build, 0.0, kHuge, "the time since the list was built");

  // Particles: every array of one length, finite, centres inside the box, masses those of the radii.
  const std::size_t n = particles_.size();
  if (packing_.particles != n) fail(fmt::format("{} particles, but the packing report counts {}", n, packing_.particles));
  auto& particles = const_cast<Particles&>(particles_);
  const auto arrays = particles.arrays();
  for (std::size_t k = 0; k < arrays.size(); ++k) {
    if (arrays[k]->size() != n)
      fail(fmt::format("{} has {} values for {} particles", Particles::array_names[k], arrays[k]->size(), n));
    for (std::size_t i = 0; i < n; ++i)
      if (!std::isfinite((*arrays[k])[i]))
        fail(fmt::format("{} of particle {} is {}", Particles::array_names[k], i, (*arrays[k])[i]));
  }
  if (particles_.id.size() != n) fail(fmt::format("{} particle ids for {} particles", particles_.id.size(), n));
  std::vector<bool> seen(n, false);
  for (std::uint32_t id : particles_.id) {
    if (id >= n || seen[id]) fail(fmt::format("the particle ids are not a permutation of 0 .. {}", n - 1));
    seen[id] = true;
  }
  // The wrap keeps x and z below a and c; y can round up to b itself when it wraps from just below 0.
  const Particles& p = particles_;
  const auto near = [](double a, double b) { return std::abs(a - b) <= 1e-12 * std::abs(b); };
  double largest_radius = 0.0;
  for (std::size_t i = 0; i < n; ++i) {
    if (!(p.x[i] >= 0.0 && p.x[i] <= box_.a && p.y[i] >= 0.0 && p.y[i] <= box_.b && p.z[i] >= 0.0 &&
          p.z[i] <= box_.c))
      fail(fmt::format("particle {} at ({}, {}, {}) is outside the box", i, p.x[i], p.y[i], p.z[i]));
    const double d = 2.0 * p.radius[i];
    const double mass = std::numbers::pi * d * d * d / 6.0;
    if (!(p.radius[i] > 0.0) || !near(p.mass[i], mass) || !near(p.inv_mass[i], 1.0 / mass) ||
        !near(p.inv_inertia[i], 1.0 / (mass * d * d / 10.0)))
      fail(fmt::format("particle {}: its mass or inertia is not that of a sphere of radius {}", i, p.radius[i]));
    largest_radius = std::max(largest_radius, p.radius[i]);
  }

  // The neighbour list: its range (largest diameter plus skin) within the shortest side and at least a
  // thousandth of the longest, which keeps the cell grid at most 2000 cells along a side; pairs in range and
  // strictly sorted; the per-pair arrays this scene's effects use as long as the list.
  finite_in(neighbors_.skin, std::numeric_limits<double>::min(), kHuge, "the neighbour skin");
  if (neighbors_.max_contact_distance != 2.0 * largest_radius)
    fail(fmt::format("the largest contact distance {} is not twice the largest radius {}",
                     neighbors_.max_contact_distance, largest_radius));
  const double range = neighbors_.max_contact_distance + neighbors_.skin;
  if (range > std::min({box_.a, box_.b, box_.c}) || std::max({box_.a, box_.b, box_.c}) > 1000.0 * range)
    fail(fmt::format("the interaction range {} does not fit the box {} x {} x {}", range, box_.a, box_.b, box_.c));
  const std::size_t pairs = neighbors_.first.size();
  if (neighbors_.second.size() != pairs)
    fail(fmt::format("{} first and {} second pair indices", pairs, neighbors_.second.size()));
  for (std::size_t k = 0; k < pairs; ++k) {
    const std::uint32_t i = neighbors_.first[k], j = neighbors_.second[k];
    if (!(i < j && j < n)) fail(fmt::format("pair {} joins particles {} and {} of {}", k, i, j, n));
    if (k > 0 && std::pair(neighbors_.first[k - 1], neighbors_.second[k - 1]) >= std::pair(i, j))
      fail(fmt::format("pair {} is out of order", k));
  }
  // The generic checks of the state list: finite values, non-negative counts, per-pair arrays.
  std::apply(
      [&](const auto&... field) {
        auto check = [&](const auto& f) {
          using T = std::remove_cvref_t<decltype(*f.value)>;
          if (f.check == StateCheck::finite) {
            if constexpr (std::is_same_v<T, double>)
              if (!std::isfinite(*f.value)) fail(fmt::format("{} is {}", f.name, *f.value));
          } else if (f.check == StateCheck::count) {
            if constexpr (std::is_same_v<T, std::int64_t>)
              if (*f.value < 0) fail(fmt::format("{} is negative ({})", f.name, *f.value));
          } else if (f.check == StateCheck::pair_array) {
            if constexpr (requires { f.value->size(); (*f.value)[0]; }) {
              const auto& values = *f.value;
              if (values.size() != pairs && (f.used || !values.empty()))
                fail(fmt::format("{} has {} values for {} pairs", f.name, values.size(), pairs));
              for (std::size_t k = 0; k < values.size(); ++k) {
                const double v = static_cast<double>(values[k]);
                if (!std::isfinite(v)) fail(fmt::format("{} of pair {} is {}", f.name, k, v));
              }
            }
          }
        };
        (check(field), ...);
      },
      state_fields(*this));
  for (std::uint8_t flag : neighbors_.in_contact)
    if (flag > 1) fail(fmt::format("an in_contact flag is {}", flag));
  for (double c : neighbors_.damping)
    if (c < 0.0) fail(fmt::format("a dashpot coefficient is negative ({})", c));
}

}  // namespace shearstudy
