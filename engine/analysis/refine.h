// `shearstudy refine`: adds grid points in C to a study where the transition is least certain, runs them
// through the ordinary study runner, and repeats until C_t's error is below a target or a budget is spent.
// Where to add points is a pure function of the transition analysis (propose_refinement, tested on synthetic
// families); the command (engine/cli/refine_command.h) grows the study by extra grids, so the new points are
// ordinary runs of that study.
#pragma once

#include <optional>
#include <string>
#include <vector>

#include "engine/analysis/analysis.h"

namespace shearstudy {

struct RefineOptions {
  std::string db_path;
  std::string study;
  std::string quantity = "P";   // the quantity whose crossings locate C_t
  double target = 0.005;        // stop once C_t_err <= target
  int budget_runs = 40;         // new runs at most, over all rounds (a new C costs one run per K* and replica)
  int max_rounds = 8;
  int points_per_round = 2;     // new C values per round at most
  double min_spacing = 0.0025;  // a new C keeps at least this distance from every C of the family
  int threads = 0;              // as `run --threads`; 0: every core
  bool quiet = false;
  // Where the grown study file is written before each round (it reproduces the study with `shearstudy run`).
  // Default: next to the database, "<db stem>.<study>.refined.json". An existing file there is replaced only
  // if it holds the study's stored definition; never the database or its lock.
  std::optional<std::string> study_out;
};

// A proposed grid point and why.
struct RefinePoint {
  double C = 0.0;
  std::string reason;  // "crossing K* 1e3/1e6 in [0.58, 0.6], model error 0.0017", "regime boundary ..."
};

// The new C values for one round, at most options.points_per_round, alternating between the two needs:
//  - crossings: the intervals holding used crossings, ranked by their share of C_t's model error
//    (sum over the interval's crossings of w_j x_err_model_j, w_j = 1 / x_err_j^2); refining an interval is
//    what shrinks its model error, while the statistical error only falls with longer runs;
//  - the regime boundary: the intervals between neighbouring C whose sigma_xy exponents carry different
//    regime labels (inertial, intermediate, quasi-static), widest first.
// Each proposal is its interval's midpoint rounded to 1e-4; an interval too narrow to hold a point at least
// min_spacing from both ends is skipped. The list is empty when nothing is left to refine.
std::vector<RefinePoint> propose_refinement(const TransitionFamily& family, const RefineOptions& options);

}  // namespace shearstudy
