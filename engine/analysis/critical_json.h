// The JSON of `shearstudy analyze critical --json` (and of its analyses rows): one object per family with the
// scaling fits, their residuals per point, the crossings' extrapolation and the comparison of the two routes. NaN is
// written as null.
#pragma once

#include <nlohmann/json_fwd.hpp>

#include "engine/analysis/critical.h"

namespace shearstudy {

nlohmann::json critical_fit_json(const CriticalFit& fit);
nlohmann::json critical_family_json(const CriticalFamily& family);
// What the document says about the method, once at its top.
nlohmann::json critical_method_json(const CriticalOptions& options);

}  // namespace shearstudy
