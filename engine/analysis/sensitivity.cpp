// The sensitivity analysis around a study's reference point (the paper's Fig. 3): the one-at-a-time series of
// every parameter and the trend of every indicator along it.
#include "engine/analysis/analysis.h"

#include <algorithm>
#include <utility>

#include <nlohmann/json.hpp>

#include "engine/analysis/point_keys.h"
#include "engine/study/study.h"

namespace shearstudy {

using nlohmann::json;
using point_keys::column;
using point_keys::same_except;

const std::vector<SensitivityIndicator>& sensitivity_indicators() {
  static const std::vector<SensitivityIndicator> indicators = {
      {"Gamma", Quantity::Gamma, std::nullopt},
      {"W", Quantity::W, std::nullopt},
      {"E", Quantity::E, std::nullopt},
      {"sigma_yy", Quantity::sigma_yy, std::nullopt},
      {"Gamma_f/Gamma", Quantity::Gamma_f, Quantity::Gamma_c},
      {"T_r/T", Quantity::T_r, Quantity::T_t},
      {"P_s/P", Quantity::P_s, Quantity::P_n},
      {"sigma_yy_contact/sigma_yy", Quantity::sigma_yy_contact, Quantity::sigma_yy_kinetic},
  };
  return indicators;
}

ValueError indicator_value(const GridPoint& point, const SensitivityIndicator& indicator) {
  if (!indicator.rest) return point.value(indicator.quantity);
  return component_share(point.value(indicator.quantity), point.value(*indicator.rest));
}

RunSpec reference_point(const std::string& base_json) {
  try {
    return run_spec_from_json(json::parse(base_json));
  } catch (const std::exception&) {
    return RunSpec{};
  }
}

SensitivityAnalysis analyze_sensitivity(std::span<const GridPoint> points, const RunSpec& reference) {
  SensitivityAnalysis out;
  for (std::size_t i = 0; i < points.size() && !out.reference; ++i)
    if (same_except(points[i].params, reference, {})) out.reference = i;
  if (!out.reference) return out;
  const std::size_t ref = *out.reference;

  for (const PointParameter& parameter : point_parameters()) {
    std::vector<std::size_t> members = {ref};
    for (std::size_t i = 0; i < points.size(); ++i)
      if (i != ref && same_except(points[i].params, reference, parameter.columns)) members.push_back(i);
    if (members.size() < 2) continue;
    const std::string_view first = parameter.columns.front();
    std::sort(members.begin(), members.end(), [&](std::size_t a, std::size_t b) {
      return column(first).value(points[a].params) < column(first).value(points[b].params);
    });
    SensitivitySeries series;
    series.parameter = std::string(parameter.name);
    series.reference_value = column(first).value(reference);
    series.points = members;
    for (std::size_t i : members) series.values.push_back(column(first).value(points[i].params));
    for (const SensitivityIndicator& indicator : sensitivity_indicators()) {
      std::vector<ValueError> values;
      std::vector<double> y, e;
      for (std::size_t i : members) {
        values.push_back(indicator_value(points[i], indicator));
        y.push_back(values.back().value);
        e.push_back(values.back().err);
      }
      series.trends.push_back(classify_trend(series.values, y, e));
      series.indicators.push_back(std::move(values));
    }
    out.series.push_back(std::move(series));
  }
  return out;
}

}  // namespace shearstudy
