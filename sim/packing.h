// The packing builder: N polydisperse spheres at exactly the volume fraction C, relaxed before shear starts.
// Method: stratified diameters (so the size distribution is exactly uniform and the mean diameter exactly D),
// rescaled by a common factor so that the solid volume is exactly C V; random centres; then the radii grow in
// stages, each relaxed by FIRE energy minimisation (Bitzek et al., PRL 97, 170201, 2006) of frictionless
// linear springs. Below jamming the final minimisation removes the overlaps; above it (C = 0.65) it stops at a
// mechanically relaxed (force-balanced) packing whose overlaps carry load, and reports them.
#pragma once

#include <cstddef>
#include <cstdint>
#include <stdexcept>

#include "sim/particles.h"
#include "sim/scene.h"

namespace shearstudy {

class PackingError : public std::runtime_error {
  using std::runtime_error::runtime_error;
};

// What the packing builder did before shear started.
struct PackingReport {
  std::size_t particles = 0;
  double volume_fraction = 0.0;  // reached, sum of particle volumes / box volume
  double max_overlap = 0.0;      // largest overlap when shear starts, in mean diameters
  double mean_overlap = 0.0;     // over contacts
  double coordination = 0.0;     // Z of the relaxed packing
  bool jammed = false;           // the relaxed packing kept overlaps that carry load (above jamming)
  std::int64_t iterations = 0;   // relaxation iterations
};

struct PackingResult {
  Particles particles;  // positions and radii; velocities zero
  PackingReport report;
};

// Largest overlap (in D) a packing below jamming may keep when shear starts.
inline constexpr double kUnjammedOverlapTolerance = 0.002;
// Largest overlap any relaxed packing may keep; beyond it the volume fraction is out of reach.
inline constexpr double kMaxRelaxedOverlap = 0.05;

// Deterministic for a scene's seed, C, box and diameter distribution; independent of K*, e and mu (for linear
// springs the relaxed positions do not depend on the stiffness). Throws PackingError for an unreachable C.
PackingResult build_packing(const SceneParams& scene);

// Number of particles at volume fraction C for a box and diameter distribution: C times
// particles_at_full_volume, rounded.
std::size_t particle_count(const SceneParams& scene);
// Box volume / mean particle volume: the particle count per unit of C (unrounded).
double particles_at_full_volume(const SceneParams& scene);

}  // namespace shearstudy
