// The measured quantities: one name each, used from the kernel to the SQL column.
// All are dimensionless as in ../shared/physics.md: stresses and energies per volume in units of
// rho D^2 gammadot^2, rates (W, Gamma) in rho D^2 gammadot^3. Normal stresses are positive in compression,
// shear stresses are the Cauchy shear stress sigma_ab = -(1/V) sum r_a f_b - (1/V) sum m u'_a u'_b (a != b),
// with a the branch-vector (plane-normal) index and b the force index: W = gammadot * sigma_yx exactly.
#pragma once

#include <array>
#include <cstddef>
#include <optional>
#include <string_view>

namespace shearstudy {

// X(name, description). Order is the storage order of a Sample; append new quantities at the end.
#define SHEARSTUDY_QUANTITIES(X)                                                              \
  X(sigma_xx, "normal stress xx (contact + kinetic), positive in compression")                 \
  X(sigma_yy, "normal stress yy, positive in compression (the paper's sigma_22)")              \
  X(sigma_zz, "normal stress zz, positive in compression")                                     \
  X(sigma_xy, "shear stress, branch x / force y (the paper's sigma_12)")                       \
  X(sigma_yx, "shear stress, branch y / force x: the power component, W = gammadot sigma_yx")  \
  X(sigma_xz, "shear stress, branch x / force z")                                              \
  X(sigma_yz, "shear stress, branch y / force z")                                              \
  X(sigma_xx_contact, "contact part of sigma_xx")                                              \
  X(sigma_yy_contact, "contact part of sigma_yy")                                              \
  X(sigma_zz_contact, "contact part of sigma_zz")                                              \
  X(sigma_xy_contact, "contact part of sigma_xy")                                              \
  X(sigma_yx_contact, "contact part of sigma_yx")                                              \
  X(sigma_xz_contact, "contact part of sigma_xz")                                              \
  X(sigma_yz_contact, "contact part of sigma_yz")                                              \
  X(sigma_xx_kinetic, "kinetic (streaming) part of sigma_xx")                                  \
  X(sigma_yy_kinetic, "kinetic part of sigma_yy")                                              \
  X(sigma_zz_kinetic, "kinetic part of sigma_zz")                                              \
  X(sigma_xy_kinetic, "kinetic part of sigma_xy")                                              \
  X(sigma_yx_kinetic, "kinetic part of sigma_yx (equal to sigma_xy_kinetic)")                  \
  X(sigma_xz_kinetic, "kinetic part of sigma_xz")                                              \
  X(sigma_yz_kinetic, "kinetic part of sigma_yz")                                              \
  X(T_t, "translational kinetic energy per volume, peculiar velocity")                         \
  X(T_r, "rotational kinetic energy per volume")                                               \
  X(T, "kinetic energy per volume, T_t + T_r")                                                 \
  X(P_n, "normal elastic energy per volume, sum K_n x_n^2 / 2")                                \
  X(P_s, "tangential elastic energy per volume, sum K_s x_s^2 / 2")                            \
  X(P, "elastic energy per volume, P_n + P_s + P_r")                                           \
  X(E, "total energy per volume, T + P")                                                       \
  X(Gamma_c, "dissipation rate per volume by the normal dashpot, sum C_n xdot_n^2")            \
  X(Gamma_f, "dissipation rate per volume by sliding friction, sum mu F_n^e |slip rate|")      \
  X(Gamma, "dissipation rate per volume, Gamma_c + Gamma_f + Gamma_r")                         \
  X(W, "power input per volume by the sheared images, gammadot sigma_yx")                      \
  X(coordination, "contacts per particle, Z = 2 N_c / N")                                      \
  X(sliding_fraction, "fraction of contacts at the Coulomb limit")                             \
  X(mu_eff, "effective friction coefficient sigma_xy / sigma_yy")                               \
  X(contact_time_number, "mean duration of contacts that ended, over t_c (NaN unless measured)") \
  X(P_r, "rolling elastic energy per volume, sum K_r xi_r^2 / 2")                              \
  X(Gamma_r, "dissipation rate per volume by rolling resistance, sum mu_r F_n^e |rolling slip rate|")

enum class Quantity : std::size_t {
#define SHEARSTUDY_ENUM(name, description) name,
  SHEARSTUDY_QUANTITIES(SHEARSTUDY_ENUM)
#undef SHEARSTUDY_ENUM
};

struct QuantityInfo {
  std::string_view name;
  std::string_view description;
};

inline constexpr std::array kQuantities = {
#define SHEARSTUDY_INFO(name, description) QuantityInfo{#name, description},
    SHEARSTUDY_QUANTITIES(SHEARSTUDY_INFO)
#undef SHEARSTUDY_INFO
};
inline constexpr std::size_t kQuantityCount = kQuantities.size();

// The quantities whose standard error decides when a run has reached enough samples.
inline constexpr std::array kKeyQuantities = {Quantity::W, Quantity::Gamma, Quantity::P, Quantity::E,
                                              Quantity::sigma_xy, Quantity::sigma_yy};

inline constexpr std::string_view quantity_name(Quantity q) { return kQuantities[static_cast<std::size_t>(q)].name; }

inline std::optional<Quantity> quantity_from_name(std::string_view name) {
  for (std::size_t i = 0; i < kQuantityCount; ++i)
    if (kQuantities[i].name == name) return static_cast<Quantity>(i);
  return std::nullopt;
}

// One instantaneous measurement of every quantity, at one time step.
struct Sample {
  double strain = 0.0;
  std::array<double, kQuantityCount> values{};
  double& operator[](Quantity q) { return values[static_cast<std::size_t>(q)]; }
  double operator[](Quantity q) const { return values[static_cast<std::size_t>(q)]; }
};

}  // namespace shearstudy
