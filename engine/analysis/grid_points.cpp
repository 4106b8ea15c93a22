// Finished runs combined into grid points: the mean of the replica means, and the larger of the between-replica
// and the within-run standard errors (analysis.h).
#include "engine/analysis/analysis.h"

#include <algorithm>
#include <cmath>
#include <map>
#include <numeric>
#include <utility>

#include "engine/analysis/point_keys.h"

namespace shearstudy {

using point_keys::point_key;

namespace {

constexpr double kNaN = kAnalysisNaN;

}  // namespace

std::vector<GridPoint> grid_points(std::span<const RunSummary> runs) {
  struct Accumulator {
    GridPoint point;
    std::array<std::vector<double>, kQuantityCount> means, errs;
  };
  std::map<std::pair<std::int64_t, std::vector<double>>, Accumulator> points;
  for (const RunSummary& run : runs) {
    Accumulator& acc = points[{run.study_id, point_key(run.params)}];
    acc.point.study_id = run.study_id;
    acc.point.study = run.study;
    acc.point.params = run.params;
    acc.point.replicas += 1;
    if (run.status == run_status::not_converged) acc.point.not_converged += 1;
    for (std::size_t q = 0; q < kQuantityCount; ++q) {
      if (std::isnan(run.mean[q])) continue;
      acc.means[q].push_back(run.mean[q]);
      acc.errs[q].push_back(run.err[q]);
    }
  }

  std::vector<GridPoint> out;
  for (auto& [key, acc] : points) {
    GridPoint& p = acc.point;
    for (std::size_t q = 0; q < kQuantityCount; ++q) {
      const auto& m = acc.means[q];
      const auto& e = acc.errs[q];
      const double n = static_cast<double>(m.size());
      if (m.empty()) {
        p.mean[q] = p.err[q] = kNaN;
        continue;
      }
      p.mean[q] = std::accumulate(m.begin(), m.end(), 0.0) / n;
      if (m.size() == 1) {
        p.err[q] = e[0];
        continue;
      }
      double sum_sq = 0.0;
      for (double v : e) sum_sq += v * v;
      const double between = sample_stddev(m) / std::sqrt(n);
      const double within = std::sqrt(sum_sq) / n;
      p.err[q] = std::isfinite(within) ? std::max(between, within) : between;
    }
    out.push_back(std::move(p));
  }
  return out;
}

}  // namespace shearstudy
