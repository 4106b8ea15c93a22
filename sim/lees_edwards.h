// The periodic box with Lees-Edwards images in y (physics.md, "Frame and boundaries"). It owns the image offset,
// the minimum image of a branch vector and the wrap of a particle that leaves the box.
#pragma once

#include <cmath>

namespace shearstudy {

struct LeesEdwardsBox {
  double a = 10.0, b = 10.0, c = 10.0;  // lengths along x (flow), y (gradient), z (vorticity)
  double shear_rate = 1.0;               // gammadot; the image above moves with +gammadot * b along x
  double offset = 0.0;                   // x shift of the image above, gammadot * b * t kept in [0, a)

  double volume() const { return a * b * c; }

  // Moves the images on by dt. The offset is kept modulo a, so its precision does not decay with strain.
  void advance(double dt) {
    offset += shear_rate * b * dt;
    if (offset >= a) offset -= a * std::floor(offset / a);
  }

  // Minimum image of r_i - r_j for positions inside the box: shifts by one image in y (with the x offset that
  // image carries), then wraps x and z. Valid while every side exceeds twice the largest interaction range.
  void minimum_image(double& dx, double& dy, double& dz) const {
    const double image_y = std::round(dy / b);
    dy -= image_y * b;
    dx -= image_y * offset;
    dx -= a * std::round(dx / a);
    dz -= c * std::round(dz / c);
  }

  // The same for two positions that are both inside the box (|dx| < a, |dy| < b, |dz| < c), as in the force
  // loop and the list build: one comparison for the y image (almost never taken), then x and z rounded to the
  // nearest period by multiplying with the inverse. Pairs cross a face in a pattern the branch predictor cannot
  // learn, so branches there cost more than the rounding (bench/README.md, item 5). The result is the nearest
  // image; it can differ from subtracting a period twice only in the last bit, when the sheared image moved dx
  // past 1.5 a.
  void minimum_image_in_box(double& dx, double& dy, double& dz) const {
    if (dy > 0.5 * b) {
      dy -= b;
      dx -= offset;
    } else if (dy < -0.5 * b) {
      dy += b;
      dx += offset;
    }
    dx -= a * std::nearbyint(dx * (1.0 / a));
    dz -= c * std::nearbyint(dz * (1.0 / c));
  }

  // Brings a position back into [0, a) x [0, b) x [0, c). Crossing y shifts x by the offset; the peculiar
  // velocity is continuous across the boundary, so it needs no change.
  void wrap(double& x, double& y, double& z) const {
    if (y >= b) {
      y -= b;
      x -= offset;
    } else if (y < 0.0) {
      y += b;
      x += offset;
    }
    if (x >= a || x < 0.0) x -= a * std::floor(x / a);
    if (z >= c || z < 0.0) z -= c * std::floor(z / c);
    // floor can round a tiny negative up to exactly a; keep the half-open interval.
    if (x >= a) x -= a;
    if (z >= c) z -= c;
  }
};

}  // namespace shearstudy
