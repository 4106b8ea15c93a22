// The measured quantities: one name each, used from the kernel to the SQL column.
// All are dimensionless as in docs/physics.md: stresses and energies per volume in units of
// rho D^2 gammadot^2, rates (W, Gamma) in rho D^2 gammadot^3. Normal stresses are positive in compression,
// shear stresses are the Cauchy shear stress sigma_ab = -(1/V) sum r_a f_b - (1/V) sum m u'_a u'_b (a != b),
// with a the branch-vector (plane-normal) index and b the force index: W = gammadot * sigma_yx exactly.
#pragma once

#include <array>
#include <cstddef>
#include <optional>
#include <string_view>

namespace shearstudy {

// X(name, unit, description): the unit of the dimensionless value ("1" for a pure number), and what it is,
// with the paper's symbol where it has one. Order is the storage order of a Sample; append new quantities at the end.
#define SHEARSTUDY_QUANTITIES(X)                                                              \
  X(sigma_xx, "rho D^2 gammadot^2", "normal stress xx (contact + kinetic), positive in compression")                  \
  X(sigma_yy, "rho D^2 gammadot^2", "normal stress sigma_yy*, positive in compression (the paper's sigma_22)")        \
  X(sigma_zz, "rho D^2 gammadot^2", "normal stress zz, positive in compression")                                      \
  X(sigma_xy, "rho D^2 gammadot^2", "shear stress sigma_xy*, branch x / force y (the paper's sigma_12)")              \
  X(sigma_yx, "rho D^2 gammadot^2", "shear stress, branch y / force x: the power component, W = gammadot sigma_yx")   \
  X(sigma_xz, "rho D^2 gammadot^2", "shear stress, branch x / force z")                                               \
  X(sigma_yz, "rho D^2 gammadot^2", "shear stress, branch y / force z")                                               \
  X(sigma_xx_contact, "rho D^2 gammadot^2", "contact part of sigma_xx")                                               \
  X(sigma_yy_contact, "rho D^2 gammadot^2", "contact part of sigma_yy")                                               \
  X(sigma_zz_contact, "rho D^2 gammadot^2", "contact part of sigma_zz")                                               \
  X(sigma_xy_contact, "rho D^2 gammadot^2", "contact part of sigma_xy")                                               \
  X(sigma_yx_contact, "rho D^2 gammadot^2", "contact part of sigma_yx")                                               \
  X(sigma_xz_contact, "rho D^2 gammadot^2", "contact part of sigma_xz")                                               \
  X(sigma_yz_contact, "rho D^2 gammadot^2", "contact part of sigma_yz")                                               \
  X(sigma_xx_kinetic, "rho D^2 gammadot^2", "kinetic (streaming) part of sigma_xx")                                   \
  X(sigma_yy_kinetic, "rho D^2 gammadot^2", "kinetic part of sigma_yy")                                               \
  X(sigma_zz_kinetic, "rho D^2 gammadot^2", "kinetic part of sigma_zz")                                               \
  X(sigma_xy_kinetic, "rho D^2 gammadot^2", "kinetic part of sigma_xy")                                               \
  X(sigma_yx_kinetic, "rho D^2 gammadot^2", "kinetic part of sigma_yx (equal to sigma_xy_kinetic)")                   \
  X(sigma_xz_kinetic, "rho D^2 gammadot^2", "kinetic part of sigma_xz")                                               \
  X(sigma_yz_kinetic, "rho D^2 gammadot^2", "kinetic part of sigma_yz")                                               \
  X(T_t, "rho D^2 gammadot^2", "translational kinetic energy per volume T_t*, peculiar velocity")                     \
  X(T_r, "rho D^2 gammadot^2", "rotational kinetic energy per volume T_r*")                                           \
  X(T, "rho D^2 gammadot^2", "kinetic energy per volume T* = T_t + T_r")                                              \
  X(P_n, "rho D^2 gammadot^2", "normal elastic energy per volume P_n*, sum K_n x_n^2 / 2")                            \
  X(P_s, "rho D^2 gammadot^2", "tangential elastic energy per volume P_s*, sum K_s x_s^2 / 2")                        \
  X(P, "rho D^2 gammadot^2", "elastic energy per volume P* = P_n + P_s + P_r (the paper's P*; an energy, not a pressure)")  \
  X(E, "rho D^2 gammadot^2", "total energy per volume E* = T + P")                                                    \
  X(Gamma_c, "rho D^2 gammadot^3", "dissipation rate per volume by the normal dashpot, sum C_n xdot_n^2")             \
  X(Gamma_f, "rho D^2 gammadot^3", "dissipation rate per volume by sliding friction, sum mu F_n^e |slip rate|")       \
  X(Gamma, "rho D^2 gammadot^3", "dissipation rate per volume Gamma* = Gamma_c + Gamma_f + Gamma_r")                            \
  X(W, "rho D^2 gammadot^3", "power input per volume by the sheared images W* = gammadot sigma_yx")                   \
  X(coordination, "1", "contacts per particle, Z = 2 N_c / N")                                                        \
  X(sliding_fraction, "1", "fraction of contacts at the Coulomb limit")                                               \
  X(mu_eff, "1", "effective friction coefficient mu_eff = sigma_xy / sigma_yy")                                       \
  X(contact_time_number, "1", "mean duration of contacts that ended, over t_c (NaN unless measured)") \
  X(P_r, "rho D^2 gammadot^2", "rolling elastic energy per volume P_r*, sum K_r xi_r^2 / 2")                         \
  X(Gamma_r, "rho D^2 gammadot^3", "dissipation rate per volume by rolling resistance, sum mu_r F_n^e |rolling slip rate|")

enum class Quantity : std::size_t {
#define SHEARSTUDY_ENUM(name, unit, description) name,
  SHEARSTUDY_QUANTITIES(SHEARSTUDY_ENUM)
#undef SHEARSTUDY_ENUM
};

struct QuantityInfo {
  std::string_view name;
  std::string_view unit;  // "1" for a pure number
  std::string_view description;
};

inline constexpr std::array kQuantities = {
#define SHEARSTUDY_INFO(name, unit, description) QuantityInfo{#name, unit, description},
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
