// The keys by which the analyses compare grid points: a point's value in one point column, its point columns as one
// key (some left out), and equality but for some columns. Internal to engine/analysis/.
#pragma once

#include <span>
#include <string_view>
#include <vector>

#include "engine/study/parameters.h"
#include "engine/study/run_spec.h"

namespace shearstudy::point_keys {

// The point column of that name; std::logic_error if there is none.
const PointColumn& column(std::string_view name);
// The values of every point column of `point` but those in `skip`, in the columns' order.
std::vector<double> point_key(const RunSpec& point, std::span<const std::string_view> skip = {});
// Whether a and b agree (same_value) in every point column but those in `skip`.
bool same_except(const RunSpec& a, const RunSpec& b, std::span<const std::string_view> skip);

}  // namespace shearstudy::point_keys
