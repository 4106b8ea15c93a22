// The cost-accuracy analysis: families of grid points by physical state, each family's most accurate point, the
// one-at-a-time series of every numerical setting around it with deviations, bounds and wall times, the
// recommendations they support, and the `analyze accuracy` command that prints and records them. The rule behind
// every number is documented in accuracy.h.
#include "engine/analysis/accuracy.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <iostream>
#include <limits>
#include <map>
#include <memory>
#include <ostream>
#include <utility>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "engine/store/store.h"
#include "engine/study/run_spec.h"
#include "engine/study/study_text.h"


namespace shearstudy {

namespace {

using nlohmann::json;

constexpr double kNaN = kAnalysisNaN;

// Values of one study come from the same JSON numbers and compare exactly; the tolerance absorbs values that
// went through arithmetic, as in analysis.cpp.
bool same_value(double a, double b) {
  return a == b || std::abs(a - b) <= 1e-9 * std::max(std::abs(a), std::abs(b));
}

bool same_values(const std::vector<double>& a, const std::vector<double>& b) {
  if (a.size() != b.size()) return false;
  for (std::size_t i = 0; i < a.size(); ++i)
    if (!same_value(a[i], b[i])) return false;
  return true;
}

const PointParameter& parameter(std::string_view name) {
  for (const PointParameter& p : point_parameters())
    if (p.name == name) return p;
  throw std::logic_error("accuracy: no point parameter " + std::string(name));
}

bool is_numerical(std::string_view name) {
  const auto& settings = numerical_settings();
  return std::any_of(settings.begin(), settings.end(), [&](const NumericalSetting& s) { return s.name == name; });
}

// The values of every physical parameter: equal for the points of one family.
std::vector<double> state_key(const RunSpec& point) {
  std::vector<double> key;
  for (const PointParameter& p : point_parameters()) {
    if (is_numerical(p.name)) continue;
    for (double v : parameter_values(point, p)) key.push_back(v);
  }
  return key;
}

// One number per setting that orders its values by accuracy (with the setting's direction): the box by volume.
double accuracy_key(const RunSpec& point, const NumericalSetting& setting) {
  const auto values = parameter_values(point, parameter(setting.name));
  double key = 1.0;
  for (double v : values) key *= v;
  return key;
}

bool more_accurate(double a, double b, const NumericalSetting& setting) {
  return setting.larger_is_more_accurate ? a > b : a < b;
}

// True if a and b agree in every point parameter but `varied`.
bool same_except(const RunSpec& a, const RunSpec& b, std::string_view varied) {
  for (const PointParameter& p : point_parameters())
    if (p.name != varied && !same_values(parameter_values(a, p), parameter_values(b, p))) return false;
  return true;
}

double setting_value(const RunSpec& point, const NumericalSetting& setting) {
  return parameter_values(point, parameter(setting.name)).front();
}

std::vector<double> cost_key(std::int64_t study_id, const RunSpec& point) {
  std::vector<double> key{static_cast<double>(study_id)};
  for (const PointParameter& p : point_parameters())
    for (double v : parameter_values(point, p)) key.push_back(v);
  return key;
}

AccuracyRecommendation recommend(const std::vector<AccuracyRow>& rows, double tolerance) {
  AccuracyRecommendation out;
  out.tolerance = tolerance;
  const AccuracyRow& reference = rows.back();
  // From the most accurate row down, as long as every row passes: the qualifying rows.
  for (std::size_t i = rows.size() - 1; i-- > 0;) {
    const AccuracyRow& row = rows[i];
    if (!(row.bound <= tolerance)) break;
    if (!std::isfinite(row.cost.particle_steps)) continue;
    if (!out.row || row.cost.particle_steps < rows[*out.row].cost.particle_steps) out.row = i;
  }
  if (!out.row) return out;
  const PointCost& cost = rows[*out.row].cost;
  if (reference.cost.particle_steps > 0.0) out.cost_fraction = cost.particle_steps / reference.cost.particle_steps;
  if (reference.cost.wall_s > 0.0) out.wall_fraction = cost.wall_s / reference.cost.wall_s;
  return out;
}

}  // namespace

const std::vector<NumericalSetting>& numerical_settings() {
  static const std::vector<NumericalSetting> settings = {
      {"n_dt", true, false},       {"box", true, false},         {"target_error", false, true},
      {"max_strain", true, true},  {"min_strain", true, true},   {"min_samples", true, true},
      {"sample_interval", false, false}, {"check_interval", true, true},
  };
  return settings;
}

Deviation deviation_from(ValueError x, ValueError reference, bool nested) {
  Deviation d;
  if (!std::isfinite(x.value) || !std::isfinite(reference.value)) return d;
  d.value = x.value - reference.value;
  d.err = nested ? std::sqrt(std::abs(x.err * x.err - reference.err * reference.err))
                 : std::hypot(x.err, reference.err);
  if (reference.value == 0.0) return d;
  d.relative = d.value / std::abs(reference.value);
  d.relative_err = d.err / std::abs(reference.value);
  d.bound = std::abs(d.relative) + kAccuracySigmas * d.relative_err;
  return d;
}

std::vector<AccuracyPoint> accuracy_points(std::span<const GridPoint> points, std::span<const RunCost> costs) {
  std::map<std::vector<double>, PointCost> by_point;
  for (const RunCost& run : costs) {
    PointCost& cost = by_point[cost_key(run.study_id, run.params)];
    cost.particle_steps += run.particle_count * run.steps;
    cost.strain += run.total_strain;
    cost.wall_s += run.wall_packing_s + run.wall_shearing_s;
    cost.runs += 1;
  }

  std::vector<AccuracyPoint> out;
  for (const GridPoint& point : points) {
    AccuracyPoint p{point, {}};
    // Both keys come from the same columns read as doubles: the lookup is exact.
    if (const auto it = by_point.find(cost_key(p.point.study_id, p.point.params)); it != by_point.end())
      p.cost = it->second;
    out.push_back(std::move(p));
  }
  return out;
}

std::vector<AccuracyFamily> analyze_accuracy(std::span<const AccuracyPoint> points,
                                             std::span<const double> tolerances) {
  // Families by physical state, in order of first appearance.
  std::vector<std::vector<std::size_t>> groups;
  std::vector<std::vector<double>> keys;
  for (std::size_t i = 0; i < points.size(); ++i) {
    const auto key = state_key(points[i].point.params);
    std::size_t g = 0;
    while (g < keys.size() && !same_values(keys[g], key)) ++g;
    if (g == keys.size()) {
      keys.push_back(key);
      groups.emplace_back();
    }
    groups[g].push_back(i);
  }

  std::vector<AccuracyFamily> families;
  for (const auto& members : groups) {
    AccuracyFamily family;
    family.points = members.size();
    family.state = points[members.front()].point.params;

    // The most accurate value of every setting, and the point that has them all.
    std::vector<double> best;
    for (const NumericalSetting& s : numerical_settings()) {
      double b = accuracy_key(points[members.front()].point.params, s);
      for (std::size_t i : members)
        if (const double k = accuracy_key(points[i].point.params, s); more_accurate(k, b, s)) b = k;
      best.push_back(b);
    }
    for (std::size_t i : members) {
      bool all_best = true;
      for (std::size_t s = 0; s < best.size(); ++s)
        all_best = all_best && same_value(accuracy_key(points[i].point.params, numerical_settings()[s]), best[s]);
      if (all_best) {
        family.reference = i;
        break;
      }
    }
    if (!family.reference) {
      families.push_back(std::move(family));
      continue;
    }
    const AccuracyPoint& ref = points[*family.reference];
    family.state = ref.point.params;

    for (const NumericalSetting& setting : numerical_settings()) {
      std::vector<std::size_t> varied;
      for (std::size_t i : members)
        if (i != *family.reference && same_except(points[i].point.params, ref.point.params, setting.name))
          varied.push_back(i);
      if (varied.empty()) continue;
      // Least accurate first.
      std::stable_sort(varied.begin(), varied.end(), [&](std::size_t a, std::size_t b) {
        return more_accurate(accuracy_key(points[b].point.params, setting),
                             accuracy_key(points[a].point.params, setting), setting);
      });
      varied.push_back(*family.reference);

      AccuracySeries series;
      series.setting = std::string(setting.name);
      series.larger_is_more_accurate = setting.larger_is_more_accurate;
      series.reference_value = setting_value(ref.point.params, setting);
      std::vector<double> values, work;
      for (std::size_t i : varied) {
        const AccuracyPoint& p = points[i];
        AccuracyRow row;
        row.value = setting_value(p.point.params, setting);
        row.point = i;
        row.reference = i == *family.reference;
        row.cost = p.cost;
        row.replicas = p.point.replicas;
        row.not_converged = p.point.not_converged;
        row.bound = row.reference ? 0.0 : -std::numeric_limits<double>::infinity();
        for (std::size_t q = 0; q < kAccuracyQuantityCount; ++q) {
          row.measured[q] = p.point.value(kAccuracyQuantities[q]);
          if (row.reference) {
            row.deviations[q] = {0.0, 0.0, 0.0, 0.0, 0.0};
            continue;
          }
          row.deviations[q] = deviation_from(row.measured[q], ref.point.value(kAccuracyQuantities[q]), setting.nested);
          const double b = row.deviations[q].bound;
          row.bound = std::isnan(b) || std::isnan(row.bound) ? kNaN : std::max(row.bound, b);
        }
        values.push_back(row.value);
        work.push_back(row.cost.particle_steps);
        series.rows.push_back(row);
      }
      const std::vector<double> no_errors(values.size(), 0.0);
      series.cost_fit = fit_power_law(values, work, no_errors);
      for (double tolerance : tolerances) series.recommendations.push_back(recommend(series.rows, tolerance));
      family.series.push_back(std::move(series));
    }
    families.push_back(std::move(family));
  }
  return families;
}

std::vector<SettingRecommendation> recommend_settings(std::span<const AccuracyFamily> families,
                                                      std::span<const double> tolerances) {
  std::vector<SettingRecommendation> out;
  for (const NumericalSetting& setting : numerical_settings())
    for (std::size_t t = 0; t < tolerances.size(); ++t) {
      SettingRecommendation r;
      r.setting = std::string(setting.name);
      r.tolerance = tolerances[t];
      std::optional<double> value;
      for (const AccuracyFamily& family : families)
        for (const AccuracySeries& series : family.series) {
          if (series.setting != setting.name) continue;
          ++r.families;
          const AccuracyRecommendation& rec = series.recommendations[t];
          if (!rec.row) {
            ++r.missing;
            continue;
          }
          const double v = series.rows[*rec.row].value;
          if (!value || more_accurate(v, *value, setting)) value = v;
        }
      if (r.families == 0) continue;
      if (r.missing == 0) r.value = value;
      out.push_back(std::move(r));
    }
  return out;
}

// ---------------------------------------------------------------------------------------------------------
// The command

namespace {

// NaN as JSON null (nlohmann would write null for NaN anyway; this keeps the intent visible).
json number(double x) { return std::isfinite(x) ? json(x) : json(nullptr); }


std::string percent(double x, int decimals = 2) {
  if (std::isnan(x)) return "-";
  return fmt::format("{:.{}f}", 100.0 * x, decimals);
}

std::string tolerance_text(double tolerance) { return fmt::format("{:g}%", 100.0 * tolerance); }

// "C = 0.6, K* = 1e4, e = 0.7, mu = 0.5" and every other physical parameter off its RunSpec default.
std::string describe_state(const RunSpec& state) {
  std::string out = fmt::format("C = {:g}, K* = {}, e = {:g}, mu = {:g}", state.scene.volume_fraction, compact_number(state.scene.kstar),
                                state.scene.restitution, state.scene.friction);
  const RunSpec defaults = RunSpec{};
  for (const PointParameter& p : point_parameters()) {
    if (is_numerical(p.name) || p.name == "C" || p.name == "kstar" || p.name == "restitution" || p.name == "mu")
      continue;
    const auto v = parameter_values(state, p), d = parameter_values(defaults, p);
    if (!same_values(v, d)) out += fmt::format(", {} = {:g}", p.name, v.front());
  }
  return out;
}

std::string setting_text(const RunSpec& point, const NumericalSetting& setting) {
  const auto v = parameter_values(point, parameter(setting.name));
  if (v.size() == 3 && !(v[0] == v[1] && v[1] == v[2])) return fmt::format("{:g}x{:g}x{:g}", v[0], v[1], v[2]);
  return fmt::format("{:g}", v.front());
}

// The reference's numerical settings: n_dt, box and target_error always, the others when off their default.
std::string describe_reference(const RunSpec& reference) {
  const RunSpec defaults = RunSpec{};
  std::string out;
  for (const NumericalSetting& s : numerical_settings()) {
    const PointParameter& p = parameter(s.name);
    const bool always = s.name == "n_dt" || s.name == "box" || s.name == "target_error";
    if (!always && same_values(parameter_values(reference, p), parameter_values(defaults, p))) continue;
    out += fmt::format("{}{} = {}", out.empty() ? "" : ", ", s.name, setting_text(reference, s));
  }
  return out;
}

json state_json(const RunSpec& columns, bool numerical) {
  json j = json::object();
  for (const PointParameter& p : point_parameters()) {
    if (is_numerical(p.name) != numerical) continue;
    const auto v = parameter_values(columns, p);
    if (p.name == "n_dt")
      j["n_dt"] = static_cast<std::int64_t>(v.front());
    else if (v.size() == 1)
      j[std::string(p.name)] = v.front();
    else
      j[std::string(p.name)] = v;
  }
  return j;
}

json series_json(const AccuracySeries& s, std::span<const AccuracyPoint> points) {
  json rows = json::array();
  for (const AccuracyRow& r : s.rows) {
    json deviations = json::object();
    for (std::size_t q = 0; q < kAccuracyQuantityCount; ++q) {
      const Deviation& d = r.deviations[q];
      deviations[std::string(quantity_name(kAccuracyQuantities[q]))] = {
          {"mean", number(r.measured[q].value)}, {"err", number(r.measured[q].err)},
          {"deviation", number(d.value)},        {"deviation_err", number(d.err)},
          {"relative", number(d.relative)},      {"relative_err", number(d.relative_err)},
          {"bound", number(d.bound)}};
    }
    const RunSpec& params = points[r.point].point.params;
    rows.push_back({{"value", r.value},
                    {"values", parameter_values(params, parameter(s.setting))},
                    {"reference", r.reference},
                    {"replicas", r.replicas},
                    {"not_converged", r.not_converged},
                    {"wall_s", number(r.cost.wall_s)},
                    {"strain", number(r.cost.strain)},
                    {"particle_steps", number(r.cost.particle_steps)},
                    {"bound", number(r.bound)},
                    {"quantities", deviations}});
  }
  json recommendations = json::array();
  for (const AccuracyRecommendation& rec : s.recommendations)
    recommendations.push_back({{"tolerance", rec.tolerance},
                               {"value", rec.row ? json(s.rows[*rec.row].value) : json(nullptr)},
                               {"wall_s", rec.row ? number(s.rows[*rec.row].cost.wall_s) : json(nullptr)},
                               {"particle_steps",
                                rec.row ? number(s.rows[*rec.row].cost.particle_steps) : json(nullptr)},
                               {"cost_fraction", number(rec.cost_fraction)},
                               {"wall_fraction", number(rec.wall_fraction)}});
  return {{"setting", s.setting},
          {"larger_is_more_accurate", s.larger_is_more_accurate},
          {"reference_value", s.reference_value},
          {"cost_exponent", number(s.cost_fit.exponent)},
          {"cost_exponent_err", number(s.cost_fit.exponent_err)},
          {"rows", rows},
          {"recommendations", recommendations}};
}

void print_series(std::ostream& out, const AccuracySeries& s, std::span<const AccuracyPoint> points) {
  const std::string fit = std::isfinite(s.cost_fit.exponent)
                              ? fmt::format(" (particle-steps ~ {}^{})", s.setting,
                                            std::isfinite(s.cost_fit.exponent_err)
                                                ? fmt::format("({:.2f} +- {:.2f})", s.cost_fit.exponent,
                                                              s.cost_fit.exponent_err)
                                                : fmt::format("{:.2f}", s.cost_fit.exponent))
                              : "";
  out << fmt::format("\n  {}{}\n  {:>10} {:>5} {:>8} {:>9} {:>8} {:>9}", s.setting, fit, "value", "runs", "strain",
                     "pt-steps", "work/ref", "wall s");
  for (Quantity q : kAccuracyQuantities) out << fmt::format(" {:>16}", fmt::format("{} %", quantity_name(q)));
  out << fmt::format(" {:>8}\n", "bound %");
  const AccuracyRow& reference = s.rows.back();
  const NumericalSetting* setting = nullptr;
  for (const NumericalSetting& n : numerical_settings())
    if (n.name == s.setting) setting = &n;
  for (const AccuracyRow& r : s.rows) {
    const std::string runs = fmt::format("{}{}", r.cost.runs, r.not_converged > 0 ? "*" : "");
    const double fraction =
        reference.cost.particle_steps > 0.0 ? r.cost.particle_steps / reference.cost.particle_steps : kNaN;
    out << fmt::format("  {:>10} {:>5} {:>8} {:>9} {:>8} {:>9}", setting_text(points[r.point].point.params, *setting),
                       runs, table_number(r.cost.strain, 4), table_number(r.cost.particle_steps, 2), table_number(fraction, 3),
                       table_number(r.cost.wall_s, 4));
    for (std::size_t q = 0; q < kAccuracyQuantityCount; ++q) {
      // The reference row shows its own relative error bars: what every deviation is measured against.
      const std::string cell =
          r.reference ? fmt::format("ref +-{}", percent(r.measured[q].err / std::abs(r.measured[q].value)))
                      : fmt::format("{}+-{}", percent(r.deviations[q].relative), percent(r.deviations[q].relative_err));
      out << fmt::format(" {:>16}", cell);
    }
    out << fmt::format(" {:>8}\n", r.reference ? "" : percent(r.bound));
  }
  for (const AccuracyRecommendation& rec : s.recommendations) {
    if (rec.row) {
      const AccuracyRow& r = s.rows[*rec.row];
      out << fmt::format("  within {}: {} = {} ({} of the reference's particle-steps; {} s, {} of its wall time)\n",
                         tolerance_text(rec.tolerance), s.setting, setting_text(points[r.point].point.params, *setting),
                         table_number(rec.cost_fraction, 2), table_number(r.cost.wall_s, 3), table_number(rec.wall_fraction, 2));
      continue;
    }
    // Why not: the smallest bound any cheaper setting reached.
    std::optional<std::size_t> at;
    for (std::size_t i = 0; i + 1 < s.rows.size(); ++i)
      if (std::isfinite(s.rows[i].bound) && (!at || s.rows[i].bound < s.rows[*at].bound)) at = i;
    out << fmt::format("  within {}: no setting cheaper than the reference is shown within it",
                       tolerance_text(rec.tolerance));
    if (at)
      out << fmt::format(" (smallest bound {}% at {} = {})", percent(s.rows[*at].bound),
                         s.setting, setting_text(points[s.rows[*at].point].point.params, *setting));
    out << "\n";
  }
}

}  // namespace

int analyze_accuracy_command(const AnalyzeOptions& options, std::ostream& out, std::ostream& err) {
  std::optional<ResultsStore> opened;
  try {
    opened.emplace(options.db_path, StoreOptions{.read_only = true});
  } catch (const StoreError& e) {
    err << fmt::format("shearstudy analyze accuracy: {}\n", e.what());
    return 2;
  }
  ResultsStore& store = *opened;
  try {
    const std::vector<StudyRow> studies = store.studies(options.study);
    if (options.study && studies.empty()) {
      std::string known;
      for (const StudyRow& study : store.studies()) known += (known.empty() ? "" : ", ") + study.name;
      err << fmt::format("shearstudy analyze accuracy: no study \"{}\" in {} (studies: {})\n", *options.study,
                         options.db_path, known.empty() ? "none" : known);
      return 2;
    }

    const auto all = accuracy_points(grid_points(store.finished_runs(options.study)),
                                     store.finished_run_costs(options.study));
    std::vector<double> tolerances(kAccuracyTolerances.begin(), kAccuracyTolerances.end());
    std::vector<std::string> quantity_names;
    for (Quantity q : kAccuracyQuantities) quantity_names.emplace_back(quantity_name(q));
    json document{{"analysis", "accuracy"},
                  {"quantities", quantity_names},
                  {"sigmas", kAccuracySigmas},
                  {"tolerances", tolerances},
                  {"rule", "a setting is within tol when, for every quantity, |x - x_ref| / |x_ref| + sigmas * "
                           "err / |x_ref| <= tol, and so is every more accurate setting tested, with err = sqrt(se^2 "
                           "+ se_ref^2), or sqrt(|se^2 - se_ref^2|) for the settings that only change when a run "
                           "stops (nested runs); the recommendation is the one with the fewest particle-steps"},
                  {"studies", json::array()}};
    bool warned = false;
    for (const StudyRow& study : studies) {
      std::vector<AccuracyPoint> points;
      for (const AccuracyPoint& p : all)
        if (p.point.study_id == study.id) points.push_back(p);
      const auto families = analyze_accuracy(points, tolerances);
      const auto recommendations = recommend_settings(families, tolerances);

      json section{{"study", study.name}, {"study_id", study.id}, {"families", json::array()},
                   {"recommendations", json::array()}};
      std::size_t single = 0, without_reference = 0;
      if (!options.json)
        out << fmt::format("study \"{}\": deviations of {} from the most accurate setting of each state, against "
                           "their cost\n"
                           "  deviation = (x - x_ref) / |x_ref| +- sqrt(se^2 + se_ref^2) / |x_ref| in % (settings "
                           "that only change when a run stops, whose runs share their samples: sqrt(|se^2 - "
                           "se_ref^2|));\n  bound = the largest |deviation| + {:g} error bars; "
                           "a setting is within a tolerance when its bound and that of every more accurate setting "
                           "are; the cheapest such is recommended;\n"
                           "  cost: strain, particle-steps (N x steps, load-free) and wall time (packing + shearing), "
                           "each summed over the point's runs (replicas); runs marked * reached max_strain first\n",
                           study.name, fmt::join(quantity_names, ", "), kAccuracySigmas);
      for (const AccuracyFamily& f : families) {
        json family{{"state", state_json(f.state, false)},
                    {"points", f.points},
                    {"reference", f.reference ? state_json(f.state, true) : json(nullptr)},
                    {"series", json::array()}};
        for (const AccuracySeries& s : f.series) family["series"].push_back(series_json(s, points));
        section["families"].push_back(std::move(family));
        if (!f.reference) {
          ++without_reference;
          continue;
        }
        if (f.series.empty()) {
          ++single;
          continue;
        }
        if (options.json) continue;
        out << fmt::format("\n  state {}: {} points; most accurate: {}\n", describe_state(f.state), f.points,
                           describe_reference(f.state));
        for (const AccuracySeries& s : f.series) print_series(out, s, points);
      }
      for (const SettingRecommendation& r : recommendations)
        section["recommendations"].push_back({{"setting", r.setting},
                                              {"tolerance", r.tolerance},
                                              {"value", r.value ? json(*r.value) : json(nullptr)},
                                              {"families", r.families},
                                              {"missing", r.missing}});
      if (!options.json) {
        if (single + without_reference > 0)
          out << fmt::format("\n  {} state(s) with no numerical setting varied, {} without a point most accurate in "
                             "every setting\n",
                             single, without_reference);
        if (!recommendations.empty()) {
          out << "\n  for every state of the study (the most accurate of the states' recommendations):\n";
          for (double tolerance : tolerances) {
            std::string line;
            for (const SettingRecommendation& r : recommendations) {
              if (r.tolerance != tolerance) continue;
              line += (line.empty() ? "" : "; ") +
                      (r.value ? fmt::format("{} = {:g}", r.setting, *r.value)
                               : fmt::format("{}: none shown ({} of {} states)", r.setting, r.missing, r.families));
            }
            out << fmt::format("  within {}: {}\n", tolerance_text(tolerance), line);
          }
        }
        out << "\n";
      }

      json row = section;
      row["analysis"] = "accuracy";
      row["sigmas"] = kAccuracySigmas;
      row["quantities"] = quantity_names;
      try {
        store.record_analysis("accuracy", study.id, std::nullopt, kAnalysisNaN, kAnalysisNaN, row.dump());
      } catch (const StoreError& e) {
        if (!warned) err << fmt::format("shearstudy analyze accuracy: warning: not recorded in the analyses table ({})\n", e.what());
        warned = true;
      }
      document["studies"].push_back(std::move(section));
    }
    if (options.json) out << document.dump(2) << "\n";
  } catch (const std::exception& e) {
    err << fmt::format("shearstudy analyze accuracy: {}\n", e.what());
    return 1;
  }
  return 0;
}

int analyze_accuracy_command(const AnalyzeOptions& options) {
  return analyze_accuracy_command(options, std::cout, std::cerr);
}

}  // namespace shearstudy
