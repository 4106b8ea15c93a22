// The particles as a structure of arrays: the DEM loops stream through these.
// Units are the kernel's (D = rho = gammadot = 1). Velocities are peculiar: u' = u - gammadot y x_hat.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <vector>

namespace shearstudy {

struct Particles {
  std::vector<double> x, y, z;           // centre, inside [0, a) x [0, b) x [0, c)
  std::vector<double> ux, uy, uz;        // peculiar velocity u'
  std::vector<double> wx, wy, wz;        // spin (absolute angular velocity); unused when mu = 0
  std::vector<double> fx, fy, fz;        // total contact force
  std::vector<double> tx, ty, tz;        // total contact torque about the centre; unused when mu = 0
  std::vector<double> radius, mass, inv_mass, inv_inertia;  // solid spheres: I = m d^2 / 10
  // The peculiar velocity predicted at the force time (u at the half step plus half a kick with the old force):
  // the dashpot needs the velocity at the same time as the overlap, to second order.
  std::vector<double> predicted_ux, predicted_uy, predicted_uz;
  // Peculiar displacement since the neighbour list was built: decides when it must be rebuilt.
  std::vector<double> drift_x, drift_y, drift_z;
  // Identity of each particle: the arrays are reordered along the cells at neighbour-list builds, for cache
  // locality, and id[i] is the index the particle had when the scene was built.
  std::vector<std::uint32_t> id;

  std::size_t size() const { return x.size(); }

  void resize(std::size_t n) {
    for (auto* v : arrays()) v->assign(n, 0.0);
    id.resize(n);
    for (std::size_t i = 0; i < n; ++i) id[i] = static_cast<std::uint32_t>(i);
  }

  // Every array, in a fixed order: for checkpoints and reordering.
  std::array<std::vector<double>*, 25> arrays() {
    return std::array<std::vector<double>*, 25>{&x, &y, &z, &ux, &uy, &uz, &wx, &wy, &wz, &fx, &fy, &fz, &tx, &ty,
                                                &tz, &radius, &mass, &inv_mass, &inv_inertia, &predicted_ux,
                                                &predicted_uy, &predicted_uz, &drift_x, &drift_y, &drift_z};
  }
};

}  // namespace shearstudy
