// `shearstudy analyze transition|sensitivity|balance|rheology`: the analyses of engine/analysis/analysis.h on the rows
// the results store reads out, printed as tables or one JSON document, and recorded one row per study in the
// analyses table.
#include "engine/cli/analyze_commands.h"

#include <algorithm>
#include <cmath>
#include <iostream>
#include <memory>
#include <ostream>
#include <utility>
#include <vector>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "engine/analysis/analysis.h"
#include "engine/analysis/rheology.h"
#include "engine/cli/commands.h"  // unknown_build_problem
#include "engine/store/store.h"
#include "engine/study/run_spec.h"
#include "engine/study/study_text.h"

namespace shearstudy {

namespace {

using nlohmann::json;

constexpr double kNaN = kAnalysisNaN;

// The exit statuses of docs/exit-status.md.
constexpr int kExitOk = 0;
constexpr int kExitFailed = 1;  // a store failure mid-work
constexpr int kExitUsage = 2;   // bad input, nothing done

// An open store and the studies to analyse, or the exit status of a failure already reported.
struct Session {
  std::unique_ptr<ResultsStore> store;
  std::vector<StudyRow> studies;
  int status = kExitOk;
  std::string command;
  bool warned = false;  // that the analyses are not recorded
};

// The store is opened read-only: analysing never creates, migrates or converts a file; the analyses row is
// written through ResultsStore::record_analysis().
Session open_session(const AnalyzeOptions& options, std::string_view command, std::ostream& err) {
  Session s;
  s.command = std::string(command);
  try {
    s.store = std::make_unique<ResultsStore>(options.db_path, StoreOptions{.read_only = true});
    if (const auto problem = unknown_build_problem(*s.store, options.build)) {
      err << fmt::format("shearstudy analyze {}: {}\n", command, *problem);
      s.status = kExitUsage;
      return s;
    }
    s.studies = s.store->studies(options.study);
    if (options.study && s.studies.empty()) {
      std::string known;
      for (const StudyRow& study : s.store->studies()) known += (known.empty() ? "" : ", ") + study.name;
      err << fmt::format("shearstudy analyze {}: no study \"{}\" in {} (studies: {})\n", command, *options.study,
                         options.db_path, known.empty() ? "none" : known);
      s.status = kExitUsage;
      return s;
    }
  } catch (const std::exception& e) {
    err << fmt::format("shearstudy analyze {}: {}\n", command, e.what());
    s.status = kExitUsage;
  }
  return s;
}

// Records one analysis; a store that cannot take it (read-only, busy) gets a warning once, and the analysis
// printed stands.
void record(Session& s, std::ostream& err, std::string_view kind, std::int64_t study_id,
            std::optional<std::string_view> quantity, double C_t, double C_t_err, const json& result) {
  try {
    s.store->record_analysis(kind, study_id, quantity, C_t, C_t_err, result.dump());
  } catch (const StoreError& e) {
    if (!s.warned) err << fmt::format("shearstudy analyze {}: warning: not recorded in the analyses table ({})\n", s.command, e.what());
    s.warned = true;
  }
}

std::string with_err(ValueError v) { return table_number(v.value) + "+-" + table_number(v.err, 2); }

json fixed_parameters_json(const RunSpec& fixed) {
  json j = json::object();
  for (const PointParameter& p : point_parameters()) {
    if (p.name == "C" || p.name == "kstar") continue;
    const auto values = parameter_values(fixed, p);
    if (p.name == "n_dt")
      j["n_dt"] = static_cast<std::int64_t>(values[0]);
    else if (values.size() == 1)
      j[std::string(p.name)] = values[0];
    else
      j[std::string(p.name)] = values;
  }
  return j;
}

// "e = 0.7, mu = 0.5", then every other parameter that is not at its RunSpec default.
std::string describe_fixed(const RunSpec& fixed) {
  std::string out = fmt::format("e = {:g}, mu = {:g}", fixed.scene.restitution, fixed.scene.friction);
  const RunSpec defaults = RunSpec{};
  for (const PointParameter& p : point_parameters()) {
    if (p.name == "C" || p.name == "kstar" || p.name == "restitution" || p.name == "mu") continue;
    const auto v = parameter_values(fixed, p), d = parameter_values(defaults, p);
    bool differs = false;
    for (std::size_t i = 0; i < v.size(); ++i) differs |= !same_value(v[i], d[i]);
    if (!differs) continue;
    out += fmt::format(", {} = {:g}", p.name, v[0]);
    for (std::size_t i = 1; i < v.size(); ++i) out += fmt::format("x{:g}", v[i]);
  }
  return out;
}

std::string list(std::span<const double> v) {
  std::string out;
  for (double x : v) out += (out.empty() ? "" : ", ") + fmt::format("{:g}", x);
  return out;
}

}  // namespace

std::string describe_family(const RunSpec& fixed) { return describe_fixed(fixed); }

json transition_family_json(const TransitionFamily& f) {
  json j;
  j["fixed"] = fixed_parameters_json(f.fixed);
  j["kstar"] = f.kstars;
  j["C"] = f.Cs;
  j["points"] = f.points;
  j["not_converged_runs"] = f.not_converged_runs;
  j["curves"] = json::array();
  for (const Curve& c : f.curves) {
    json curve{{"kstar", c.label}, {"C", json::array()}, {"mean", json::array()}, {"err", json::array()}};
    for (const CurvePoint& p : c.points) {
      curve["C"].push_back(p.x);
      curve["mean"].push_back(p.y);
      curve["err"].push_back(p.err);
    }
    j["curves"].push_back(curve);
  }
  j["crossings"] = json::array();
  for (const Crossing& c : f.transition.crossings)
    j["crossings"].push_back({{"kstar_a", c.label_a},
                              {"kstar_b", c.label_b},
                              {"C", c.x},
                              {"C_err", c.x_err},
                              {"C_err_statistical", c.x_err_statistical},
                              {"C_err_model", c.x_err_model},
                              {"interpolation", c.logarithmic ? "log" : "linear"},
                              {"probability", c.probability},
                              {"interval", {c.x_low, c.x_high}},
                              {"used", c.used}});
  j["C_t"] = {{"value", f.transition.C_t},
              {"err", f.transition.C_t_err},
              {"err_statistical", f.transition.C_t_err_statistical},
              {"err_model", f.transition.C_t_err_model},
              {"birge", f.transition.birge},
              {"err_independent", f.transition.C_t_err_independent},
              {"spread", f.transition.spread},
              {"crossings_used", f.transition.used}};
  j["slopes"] = json::object();
  for (const QuantitySlopes& s : f.slopes) {
    json rows = json::array();
    for (const RegimeSlope& r : s.per_C)
      rows.push_back({{"C", r.C},
                      {"exponent", r.fit.exponent},
                      {"exponent_err", r.fit.exponent_err},
                      {"chi2", r.fit.line.chi2},
                      {"dof", r.fit.line.dof},
                      {"birge", r.fit.line.birge},
                      {"points", r.fit.line.points},
                      {"regime", r.regime ? json(regime_name(*r.regime)) : json(nullptr)}});
    j["slopes"][std::string(quantity_name(s.quantity))] = rows;
  }
  return j;
}

json sensitivity_study_json(const StudyRow& study, const RunSpec& reference, const SensitivityAnalysis& analysis,
                            std::span<const GridPoint> points) {
  json section{{"study", study.name},
               {"study_id", study.id},
               {"reference", fixed_parameters_json(reference)},
               {"reference_found", analysis.reference.has_value()},
               {"parameters", json::array()}};
  section["reference"]["C"] = reference.scene.volume_fraction;
  section["reference"]["kstar"] = reference.scene.kstar;
  const auto& indicators = sensitivity_indicators();
  for (const SensitivitySeries& s : analysis.series) {
    json p{{"parameter", s.parameter},
           {"reference_value", s.reference_value},
           {"values", s.values},
           {"replicas", json::array()},
           {"indicators", json::object()}};
    for (std::size_t i : s.points) p["replicas"].push_back(points[i].replicas);
    for (std::size_t k = 0; k < indicators.size(); ++k) {
      json values = json::array(), errs = json::array();
      for (const ValueError& v : s.indicators[k]) {
        values.push_back(v.value);
        errs.push_back(v.err);
      }
      p["indicators"][std::string(indicators[k].name)] = {
          {"mean", values}, {"err", errs}, {"trend", trend_name(s.trends[k])}};
    }
    section["parameters"].push_back(std::move(p));
  }
  return section;
}

namespace {

void print_transition_family(std::ostream& out, const TransitionFamily& f, Quantity q) {
  const std::string_view name = quantity_name(q);
  out << fmt::format("\n  family {}: {} points, K* = {}; C = {}\n", describe_fixed(f.fixed), f.points, list(f.kstars),
                     list(f.Cs));
  if (f.not_converged_runs > 0)
    out << fmt::format("  {} of its runs stopped at max_strain before converging (their error bars are kept)\n",
                       f.not_converged_runs);
  const TransitionEstimate& t = f.transition;
  if (t.crossings.empty()) {
    out << fmt::format("  no crossings of {}(C) between the K* curves\n", name);
  } else {
    out << fmt::format("  crossings of {}(C), interpolated in ln {} where positive; err = statistical (+) model\n"
                       "  {:>10} {:>10} {:>9} {:>9} {:>9} {:>9} {:>6}  {:<16} {:<6} {}\n",
                       name, name, "K*_a", "K*_b", "C", "err", "stat", "model", "prob", "interval", "interp", "used");
    for (const Crossing& c : t.crossings)
      out << fmt::format("  {:>10g} {:>10g} {:>9.5f} {:>9} {:>9} {:>9} {:>6.3f}  {:<16} {:<6} {}\n", c.label_a,
                         c.label_b, c.x, table_number(c.x_err, 3), table_number(c.x_err_statistical, 3), table_number(c.x_err_model, 3),
                         c.probability, fmt::format("[{:g}, {:g}]", c.x_low, c.x_high),
                         c.logarithmic ? "log" : "linear", c.used ? "yes" : "no");
  }
  if (t.used > 0) {
    out << fmt::format("  C_t = {:.4f} +- {} (statistical {} from joint resampling, {} if the pairs were "
                       "independent; interpolation model {}; scaled by the Birge ratio {} of the crossings about "
                       "C_t when above 1); spread {} of {} crossings\n",
                       t.C_t, table_number(t.C_t_err, 2), table_number(t.C_t_err_statistical, 2), table_number(t.C_t_err_independent, 2),
                       table_number(t.C_t_err_model, 2), table_number(t.birge, 3), table_number(t.spread, 2), t.used);
    if (t.birge > 2.0)
      out << "  the crossings disagree beyond their errors: the curves do not cross at one C (the crossing drifts "
             "with K*, or the error bars are too small); C_t is then a summary, not a point\n";
  } else {
    out << "  C_t: no crossing reproduced by enough resamples\n";
  }

  out << "  exponents d ln y / d ln K* per C (weighted least squares in logarithms; error scaled by the Birge "
         "ratio when above 1)\n";
  for (const QuantitySlopes& s : f.slopes) {
    out << fmt::format("  {}\n  {:>8} {:>9} {:>8} {:>10}  {}\n", quantity_name(s.quantity), "C", "exponent", "err",
                       "chi2/dof", "regime");
    for (const RegimeSlope& r : s.per_C)
      out << fmt::format("  {:>8g} {:>9.4f} {:>8} {:>10}  {}\n", r.C, r.fit.exponent, table_number(r.fit.exponent_err, 2),
                         r.fit.line.dof > 0 ? fmt::format("{}/{}", table_number(r.fit.line.chi2, 3), r.fit.line.dof) : "-",
                         r.regime ? regime_name(*r.regime) : "");
  }
}

std::vector<GridPoint> points_of(std::span<const GridPoint> all, std::int64_t study_id) {
  std::vector<GridPoint> out;
  for (const GridPoint& p : all)
    if (p.study_id == study_id) out.push_back(p);
  return out;
}

// Whether any finished run of the points has a value of q (a quantity a study did not measure, such as
// contact_time_number without "contact_time": true, is NULL in every run).
bool measured(std::span<const GridPoint> points, Quantity q) {
  return std::any_of(points.begin(), points.end(),
                     [&](const GridPoint& p) { return !std::isnan(p.mean[static_cast<std::size_t>(q)]); });
}

std::string not_measured_text(const std::string& study, Quantity q) {
  return fmt::format("study \"{}\" never measured {}: none of its finished runs has a value of it{}", study,
                     quantity_name(q),
                     q == Quantity::contact_time_number ? " (a study measures it with \"contact_time\": true)" : "");
}

}  // namespace

int analyze_transition_command(const AnalyzeOptions& options, std::ostream& out, std::ostream& err) {
  const auto quantity = quantity_from_name(options.quantity);
  if (!quantity) {
    std::string names;
    for (const QuantityInfo& q : kQuantities) names += (names.empty() ? "" : ", ") + std::string(q.name);
    err << fmt::format("shearstudy analyze transition: unknown quantity \"{}\" (known: {})\n", options.quantity, names);
    return kExitUsage;
  }
  Session session = open_session(options, "transition", err);
  if (session.status) return session.status;
  try {
    const CrossingOptions crossing_options;
    const auto all = grid_points(session.store->finished_runs(options.study, options.build));
    // A quantity never measured has no crossings to find: that is bad input, not a result. Without --study,
    // the studies that measured it are analysed and the others named.
    std::vector<StudyRow> unmeasured;
    for (const StudyRow& study : session.studies) {
      const auto points = points_of(all, study.id);
      if (!points.empty() && !measured(points, *quantity)) unmeasured.push_back(study);
    }
    if (!unmeasured.empty() && (options.study || unmeasured.size() == session.studies.size())) {
      err << fmt::format("shearstudy analyze transition: {}\n", not_measured_text(unmeasured.front().name, *quantity));
      return kExitUsage;
    }
    std::erase_if(session.studies, [&](const StudyRow& study) {
      return std::any_of(unmeasured.begin(), unmeasured.end(), [&](const StudyRow& u) { return u.id == study.id; });
    });
    for (const StudyRow& study : unmeasured)
      if (!options.json) out << fmt::format("{} (left out)\n\n", not_measured_text(study.name, *quantity));
    json document{{"analysis", "transition"},
                  {"quantity", options.quantity},
                  {"resamples", crossing_options.resamples},
                  {"seed", crossing_options.seed},
                  {"min_probability", crossing_options.min_probability},
                  {"studies", json::array()}};
    for (const StudyRow& study : session.studies) {
      const auto points = points_of(all, study.id);
      const auto families = analyze_transition(points, *quantity, crossing_options);
      json section{{"study", study.name}, {"study_id", study.id}, {"families", json::array()}};
      for (const TransitionFamily& f : families) section["families"].push_back(transition_family_json(f));
      if (!options.json) {
        out << fmt::format("study \"{}\": transition of {} from {} grid points ({} joint resamples)\n", study.name,
                           options.quantity, points.size(), crossing_options.resamples);
        if (families.empty()) out << "  no family of points with two or more K* values\n";
        for (const TransitionFamily& f : families) print_transition_family(out, f, *quantity);
        out << "\n";
      }
      const double C_t = families.empty() ? kNaN : families.front().transition.C_t;
      const double C_t_err = families.empty() ? kNaN : families.front().transition.C_t_err;
      json row = section;
      row["analysis"] = "transition";
      row["quantity"] = options.quantity;
      record(session, err, "transition", study.id, options.quantity, C_t, C_t_err, row);
      document["studies"].push_back(std::move(section));
    }
    if (options.json) out << document.dump(2) << "\n";
  } catch (const std::exception& e) {
    err << fmt::format("shearstudy analyze transition: {}\n", e.what());
    return kExitFailed;
  }
  return kExitOk;
}

int analyze_sensitivity_command(const AnalyzeOptions& options, std::ostream& out, std::ostream& err) {
  Session session = open_session(options, "sensitivity", err);
  if (session.status) return session.status;
  try {
    const auto all = grid_points(session.store->finished_runs(options.study, options.build));
    json document{{"analysis", "sensitivity"}, {"studies", json::array()}};
    for (const StudyRow& study : session.studies) {
      const auto points = points_of(all, study.id);
      const RunSpec reference = reference_point(study.base);
      const SensitivityAnalysis analysis = analyze_sensitivity(points, reference);
      json section = sensitivity_study_json(study, reference, analysis, points);
      if (!options.json) {
        out << fmt::format("study \"{}\": sensitivity around C = {:g}, K* = {:g}, {} (the study's base)\n", study.name,
                           reference.scene.volume_fraction, reference.scene.kstar, describe_fixed(reference));
        if (!analysis.reference) out << "  no finished run at the reference state\n";
        else if (analysis.series.empty()) out << "  no parameter varied alone around the reference state\n";
        const auto& indicators = sensitivity_indicators();
        for (const SensitivitySeries& s : analysis.series) {
          out << fmt::format("\n  {} (reference {:g})\n  {:<26}", s.parameter, s.reference_value, "indicator");
          for (double v : s.values) out << fmt::format(" {:>17g}", v);
          out << fmt::format("  {}\n", "trend");
          for (std::size_t k = 0; k < indicators.size(); ++k) {
            out << fmt::format("  {:<26}", indicators[k].name);
            for (const ValueError& v : s.indicators[k]) out << fmt::format(" {:>17}", with_err(v));
            out << fmt::format("  {}\n", trend_name(s.trends[k]));
          }
        }
      }
      if (!options.json) out << "\n";
      json row = section;
      row["analysis"] = "sensitivity";
      record(session, err, "sensitivity", study.id, std::nullopt, kNaN, kNaN, row);
      document["studies"].push_back(std::move(section));
    }
    if (options.json) out << document.dump(2) << "\n";
  } catch (const std::exception& e) {
    err << fmt::format("shearstudy analyze sensitivity: {}\n", e.what());
    return kExitFailed;
  }
  return kExitOk;
}

int analyze_balance_command(const AnalyzeOptions& options, std::ostream& out, std::ostream& err) {
  Session session = open_session(options, "balance", err);
  if (session.status) return session.status;
  try {
    const std::vector<RunEnergyBalance> all = session.store->energy_balances(options.study, options.build);
    json document{{"analysis", "balance"}, {"sigmas", kBalanceSigmas}, {"studies", json::array()}};
    for (const StudyRow& study : session.studies) {
      json runs = json::array();
      std::size_t checked = 0, not_closed = 0;
      std::string table;
      for (const RunEnergyBalance& b : all) {
        if (b.study_id != study.id) continue;
        const BalanceCheck check = check_balance(b.balance, b.err);
        ++checked;
        if (!check.closed) ++not_closed;
        const SceneParams& scene = b.params.scene;
        runs.push_back({{"run_id", b.run_id},
                        {"C", scene.volume_fraction},
                        {"kstar", scene.kstar},
                        {"restitution", scene.restitution},
                        {"mu", scene.friction},
                        {"replica", b.params.replica},
                        {"status", b.status},
                        {"balance", check.balance},
                        {"err", check.err},
                        {"z", check.z},
                        {"closed", check.closed}});
        table += fmt::format("  {:>6} {:>6g} {:>9g} {:>6g} {:>6g} {:>4} {:<14} {:>11} {:>9} {:>7}  {}\n", b.run_id,
                             scene.volume_fraction, scene.kstar, scene.restitution, scene.friction, b.params.replica, b.status, table_number(check.balance, 3),
                             table_number(check.err, 2), table_number(check.z, 3), check.closed ? "" : "NOT CLOSED");
      }
      json section{{"study", study.name}, {"study_id", study.id}, {"runs_checked", checked},
                   {"not_closed", not_closed}, {"runs", runs}};
      if (!options.json) {
        out << fmt::format("study \"{}\": energy balance (W - Gamma) / W of {} finished runs; {} not closed within "
                           "{:g} error bars\n",
                           study.name, checked, not_closed, kBalanceSigmas);
        if (checked > 0)
          out << fmt::format("  {:>6} {:>6} {:>9} {:>6} {:>6} {:>4} {:<14} {:>11} {:>9} {:>7}\n", "run", "C", "K*",
                             "e", "mu", "rep", "status", "balance", "err", "z")
              << table;
        out << "\n";
      }
      json row = section;
      row["analysis"] = "balance";
      row["sigmas"] = kBalanceSigmas;
      record(session, err, "balance", study.id, std::nullopt, kNaN, kNaN, row);
      document["studies"].push_back(std::move(section));
    }
    if (options.json) out << document.dump(2) << "\n";
  } catch (const std::exception& e) {
    err << fmt::format("shearstudy analyze balance: {}\n", e.what());
    return kExitFailed;
  }
  return kExitOk;
}

namespace {

json value_json(ValueError v) { return {{"value", v.value}, {"err", v.err}}; }

json rheology_family_json(const RheologyFamily& f) {
  json j;
  j["fixed"] = fixed_parameters_json(f.fixed);
  j["points"] = json::array();
  for (const RheologyPoint& p : f.points)
    j["points"].push_back({{"C", p.C},
                           {"kstar", p.kstar},
                           {"replicas", p.replicas},
                           {"I", value_json(p.I)},
                           {"mu_eff", value_json(p.mu_eff)},
                           {"coordination", value_json(p.coordination)},
                           {"sigma_yy", value_json(p.sigma_yy)},
                           {"sigma_xy", value_json(p.sigma_xy)},
                           {"regime", regime_name(p.regime)}});
  j["rigid_points"] = f.rigid_points;
  j["quasi_static_points"] = f.quasi_static_points;
  const MuOfIFit& m = f.mu_fit;
  j["mu_fit"] = {{"model", "mu_eff = mu_s + (mu_2 - mu_s) / (1 + I_0 / I)"},
                 {"mu_s", {{"value", m.mu_s}, {"err", m.mu_s_err}}},
                 {"mu_2", {{"value", m.mu_2}, {"err", m.mu_2_err}}},
                 {"I_0", {{"value", m.I_0}, {"err", m.I_0_err}}},
                 {"chi2", m.chi2},
                 {"dof", m.dof},
                 {"birge", m.birge},
                 {"points", m.points},
                 {"weighted", m.weighted},
                 {"problem", m.problem.empty() ? json(nullptr) : json(m.problem)}};
  const COfIFit& c = f.C_fit;
  j["C_fit"] = {{"model", "C = C_max - a I"},
                {"C_max", {{"value", c.C_max}, {"err", c.C_max_err}}},
                {"a", {{"value", c.a}, {"err", c.a_err}}},
                {"chi2", c.chi2},
                {"dof", c.dof},
                {"birge", c.birge},
                {"points", c.points},
                {"weighted", c.weighted},
                {"problem", c.problem.empty() ? json(nullptr) : json(c.problem)}};
  j["C_t"] = {{"value", f.C_t}, {"err", f.C_t_err}, {"quantity", "P"}};
  j["coordination_at_C_t"] = {{"kstar", f.coordination_kstar},
                              {"value", f.coordination_at_C_t.value},
                              {"err", f.coordination_at_C_t.err},
                              {"problem", f.coordination_problem.empty() ? json(nullptr) : json(f.coordination_problem)}};
  return j;
}

void print_rheology_family(std::ostream& out, const RheologyFamily& f) {
  out << fmt::format("\n  family {}: {} points, {} rigid (sigma_xy and sigma_yy independent of K*), {} quasi-static\n",
                     describe_fixed(f.fixed), f.points.size(), f.rigid_points, f.quasi_static_points);
  out << fmt::format("  {:>7} {:>9} {:>3} {:>19} {:>19} {:>19} {:>19}  {}\n", "C", "K*", "rep", "sigma_yy*", "I",
                     "mu_eff", "Z", "regime");
  for (const RheologyPoint& p : f.points)
    out << fmt::format("  {:>7g} {:>9g} {:>3} {:>19} {:>19} {:>19} {:>19}  {}\n", p.C, p.kstar, p.replicas,
                       with_err(p.sigma_yy), with_err(p.I), with_err(p.mu_eff), with_err(p.coordination),
                       p.regime == Regime::inertial ? "rigid (inertial)" : std::string(regime_name(p.regime)));
  // A fit with chi2/dof above kMaxDescribingChi2PerDof does not describe its points: no parameter is printed.
  constexpr double kMaxDescribingChi2PerDof = 3.0;
  auto describes = [&](double chi2, int dof) { return dof > 0 && chi2 / dof <= kMaxDescribingChi2PerDof; };
  const MuOfIFit& m = f.mu_fit;
  if (std::isfinite(m.mu_s) && !describes(m.chi2, m.dof))
    out << fmt::format("  mu_eff(I) over {} rigid points: chi2/dof = {}/{} > 3: the form does not describe its points\n",
                       m.points, table_number(m.chi2, 3), m.dof);
  if (std::isfinite(m.mu_s) && describes(m.chi2, m.dof))
    out << fmt::format("  mu_eff(I) = mu_s + (mu_2 - mu_s) / (1 + I_0 / I) over {} rigid points: mu_s = {}, mu_2 = {}, "
                       "I_0 = {}; chi2/dof = {}/{}{}\n",
                       m.points, with_err({m.mu_s, m.mu_s_err}), with_err({m.mu_2, m.mu_2_err}),
                       with_err({m.I_0, m.I_0_err}), table_number(m.chi2, 3), m.dof,
                       m.birge > 1.0 ? fmt::format(" (errors scaled by the Birge ratio {})", table_number(m.birge, 3)) : "");
  if (!m.problem.empty()) out << fmt::format("  mu_eff(I): {}\n", m.problem);
  const COfIFit& c = f.C_fit;
  const bool line_describes = describes(c.chi2, c.dof);
  if (std::isfinite(c.C_max) && !line_describes)
    out << fmt::format("  C(I) over {} rigid points: chi2/dof = {}/{} > 3: the line does not describe its points\n",
                       c.points, table_number(c.chi2, 3), c.dof);
  if (std::isfinite(c.C_max) && line_describes)
    out << fmt::format("  C(I) = C_max - a I over {} rigid points: C_max = {}, a = {}; chi2/dof = {}/{}{}\n", c.points,
                       with_err({c.C_max, c.C_max_err}), with_err({c.a, c.a_err}), table_number(c.chi2, 3), c.dof,
                       c.birge > 1.0 ? fmt::format(" (errors scaled by the Birge ratio {})", table_number(c.birge, 3)) : "");
  if (!c.problem.empty()) out << fmt::format("  C(I): {}\n", c.problem);
  out << fmt::format("  C_max (I -> 0) = {}   C_t (crossings of P) = {}\n",
                     line_describes ? with_err({c.C_max, c.C_max_err}) : std::string("no result"),
                     with_err({f.C_t, f.C_t_err}));
  if (f.coordination_problem.empty())
    out << fmt::format("  coordination at C_t (K* = {:g}, interpolated in C): Z = {}\n", f.coordination_kstar,
                       with_err(f.coordination_at_C_t));
  else
    out << fmt::format("  coordination at C_t: {}\n", f.coordination_problem);
}

}  // namespace

int analyze_rheology_command(const AnalyzeOptions& options, std::ostream& out, std::ostream& err) {
  Session session = open_session(options, "rheology", err);
  if (session.status) return session.status;
  try {
    const CrossingOptions crossing_options;
    const auto all = grid_points(session.store->finished_runs(options.study));
    json document{{"analysis", "rheology"},
                  {"inertial_number", "I = gammadot D / sqrt(sigma_yy / rho) = 1 / sqrt(sigma_yy*)"},
                  {"rigid", "sigma_xy and sigma_yy exponents against K* both labelled inertial (analyze transition)"},
                  {"studies", json::array()}};
    for (const StudyRow& study : session.studies) {
      const auto points = points_of(all, study.id);
      const auto families = analyze_rheology(points, crossing_options);
      json section{{"study", study.name}, {"study_id", study.id}, {"families", json::array()}};
      for (const RheologyFamily& f : families) section["families"].push_back(rheology_family_json(f));
      if (!options.json) {
        out << fmt::format("study \"{}\": rheology of {} grid points\n", study.name, points.size());
        if (families.empty()) out << "  no family of points with two or more K* values\n";
        for (const RheologyFamily& f : families) print_rheology_family(out, f);
        out << "\n";
      }
      json row = section;
      row["analysis"] = "rheology";
      record(session, err, "rheology", study.id, std::nullopt, kNaN, kNaN, row);
      document["studies"].push_back(std::move(section));
    }
    if (options.json) out << document.dump(2) << "\n";
  } catch (const std::exception& e) {
    err << fmt::format("shearstudy analyze rheology: {}\n", e.what());
    return kExitFailed;
  }
  return kExitOk;
}

int analyze_rheology_command(const AnalyzeOptions& options) {
  return analyze_rheology_command(options, std::cout, std::cerr);
}

int analyze_transition_command(const AnalyzeOptions& options) {
  return analyze_transition_command(options, std::cout, std::cerr);
}
int analyze_sensitivity_command(const AnalyzeOptions& options) {
  return analyze_sensitivity_command(options, std::cout, std::cerr);
}
int analyze_balance_command(const AnalyzeOptions& options) {
  return analyze_balance_command(options, std::cout, std::cerr);
}

}  // namespace shearstudy
