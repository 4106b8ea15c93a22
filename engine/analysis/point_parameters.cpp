// The point parameters (the parameter table's rows of role Point, box as one parameter of three columns) and the
// keys that compare grid points (point_keys.h).
#include "engine/analysis/analysis.h"

#include <algorithm>
#include <stdexcept>
#include <utility>

#include "engine/analysis/point_keys.h"

namespace shearstudy {

namespace point_keys {

const PointColumn& column(std::string_view name) {
  for (const PointColumn& c : point_columns())
    if (c.name == name) return c;
  throw std::logic_error("analysis: no point column " + std::string(name));
}

std::vector<double> point_key(const RunSpec& point, std::span<const std::string_view> skip) {
  std::vector<double> key;
  for (const PointColumn& c : point_columns())
    if (std::find(skip.begin(), skip.end(), c.name) == skip.end()) key.push_back(c.value(point));
  return key;
}

bool same_except(const RunSpec& a, const RunSpec& b, std::span<const std::string_view> skip) {
  for (const PointColumn& c : point_columns())
    if (std::find(skip.begin(), skip.end(), c.name) == skip.end() && !same_value(c.value(a), c.value(b))) return false;
  return true;
}

}  // namespace point_keys

using point_keys::column;

const std::vector<PointParameter>& point_parameters() {
  static const std::vector<PointParameter> parameters = [] {
    std::vector<PointParameter> out;
    for (const RunParameter& p : run_parameters()) {
      if (!p.is_point()) continue;
      PointParameter point{p.column(), {}, &p};
      for (const PointColumn& c : point_columns())
        if (c.parameter == &p) point.columns.push_back(c.name);
      out.push_back(std::move(point));
    }
    return out;
  }();
  return parameters;
}

const PointParameter& point_parameter(std::string_view name) {
  for (const PointParameter& p : point_parameters())
    if (p.name == name) return p;
  throw std::logic_error("analysis: no point parameter " + std::string(name));
}

std::vector<double> parameter_values(const RunSpec& point, const PointParameter& parameter) {
  std::vector<double> values;
  for (std::string_view name : parameter.columns) values.push_back(column(name).value(point));
  return values;
}

}  // namespace shearstudy
