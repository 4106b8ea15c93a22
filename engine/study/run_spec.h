// One run of a study: a scene plus the run-level settings that decide how long it runs and what it samples.
// A study file expands into a list of these (engine/study/study.h); the results store keys runs by them.
#pragma once

#include <cstdint>
#include <string>

#include "sim/scene.h"

namespace shearstudy {

// When a run may stop: see engine/run/statistics.h for the rule.
struct SteadyStateSettings {
  double target_relative_error = 0.02;   // stderr / |mean| required of every key quantity
  double min_independent_samples = 30;   // n_eff after the transient cut, for every key quantity
  double min_strain = 10.0;              // never stop before this strain
  double max_strain = 200.0;             // stop anyway here; the run is then stored as not converged
  double check_interval_strain = 2.0;    // how often the rule is evaluated
};

struct RunSpec {
  SceneParams scene;
  double sample_interval_strain = 0.02;  // strain between samples of every quantity
  double checkpoint_interval_s = 60.0;   // wall-clock seconds between checkpoints of a running run
  SteadyStateSettings steady;
  int replica = 0;                       // 0-based replica index; the seed is derived from it
  // Physical units, stored for reference only: results are dimensionless and depend on K* alone.
  double density = 1000.0;               // rho, kg/m^3
  double diameter = 0.01;                // D, m
  double shear_rate = 31.62;             // gammadot, 1/s
};

}  // namespace shearstudy
