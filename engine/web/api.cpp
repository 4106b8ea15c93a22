// The JSON endpoints of the web status page; see api.h. Every read goes through engine/store/web_reads.h or
// the store and analysis functions that `status` and `analyze` use; numbers are the stored ones (NaN as null).
#include "engine/web/api.h"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <filesystem>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "engine/analysis/analysis.h"
#include "engine/analysis/analysis_json.h"
#include "engine/run/checkpoint.h"
#include "engine/store/web_reads.h"
#include "engine/study/study.h"

namespace shearstudy {

namespace {

using json = nlohmann::json;

// The key results of a run in /api/runs: the quantities of the stopping rule, and two that describe the flow.
const std::vector<Quantity>& key_quantities() {
  static const std::vector<Quantity> quantities = [] {
    std::vector<Quantity> q(kKeyQuantities.begin(), kKeyQuantities.end());
    q.push_back(Quantity::mu_eff);
    q.push_back(Quantity::coordination);
    return q;
  }();
  return quantities;
}

// The series of /api/run.
constexpr std::array kSeriesQuantities = {Quantity::sigma_xy, Quantity::sigma_yy, Quantity::P,           Quantity::E,
                                          Quantity::W,        Quantity::Gamma,    Quantity::coordination};

// The text of an answer. Queries and stored text may hold bytes that are not UTF-8: written as U+FFFD.
std::string body_text(const json& document) {
  return document.dump(-1, ' ', false, json::error_handler_t::replace);
}

ApiResponse error(int status, const std::string& message) { return api_error(status, message); }

// Every parameter must be one the endpoint takes, and given once.
std::optional<std::string> query_problem(const ApiQuery& query, std::initializer_list<std::string_view> allowed) {
  for (auto it = query.begin(); it != query.end(); ++it) {
    if (std::find(allowed.begin(), allowed.end(), it->first) == allowed.end()) {
      std::string names;
      for (std::string_view a : allowed) names += fmt::format("{}{}", names.empty() ? "" : ", ", a);
      return fmt::format("unknown parameter '{}' (this endpoint takes: {})", it->first,
                         names.empty() ? "none" : names);
    }
    if (query.count(it->first) > 1) return fmt::format("parameter '{}' given more than once", it->first);
  }
  return std::nullopt;
}

std::optional<std::string> value_of(const ApiQuery& query, const std::string& name) {
  const auto it = query.find(name);
  if (it == query.end()) return std::nullopt;
  return it->second;
}

// A positive id in decimal digits, or nothing.
std::optional<std::int64_t> parse_id(const std::string& text) {
  std::int64_t value = 0;
  const auto [end, problem] = std::from_chars(text.data(), text.data() + text.size(), value);
  if (problem != std::errc() || end != text.data() + text.size() || value <= 0) return std::nullopt;
  return value;
}

std::string label_of(const std::string& spec_json) {
  try {
    return describe_run(run_spec_from_json(json::parse(spec_json)));
  } catch (const std::exception&) {
    return spec_json;  // a spec of another shearstudy version
  }
}

bool finished(const StoredRun& run) {
  return run.status == run_status::done || run.status == run_status::not_converged;
}

bool unfinished(const StoredRun& run) {
  return run.status == run_status::pending || run.status == run_status::running ||
         run.status == run_status::interrupted;
}

// Particle-steps a run has done (N steps; N estimated while it runs) and has left to max_strain. A run the
// session is running counts at its strain now (`live_strain`), not at its last checkpoint.
std::pair<double, double> particle_steps(const StoredRun& run, std::optional<double> live_strain) {
  double particles = run.N ? static_cast<double>(*run.N) : 0.0, per_strain = 0.0;
  try {
    const RunSpec spec = run_spec_from_json(json::parse(run.spec_json));
    if (!run.N) particles = estimated_particle_count(spec.scene);
    per_strain = steps_per_unit_strain(spec.scene);
  } catch (const std::exception&) {
  }
  const double strain = live_strain ? *live_strain : std::isfinite(run.total_strain) ? run.total_strain : 0.0;
  const double done = live_strain ? particles * per_strain * strain
                      : run.steps ? particles * static_cast<double>(*run.steps)
                                  : 0.0;
  const double left = unfinished(run) ? particles * per_strain * std::max(0.0, run.max_strain - strain) : 0.0;
  return {done, left};
}

const LiveRun* live_run(const std::optional<LiveStatus>& live, std::int64_t run_id) {
  if (!live) return nullptr;
  for (const LiveRun& r : live->running)
    if (r.run_id == run_id) return &r;
  return nullptr;
}

json run_json(const StoredRun& run, std::span<const ParameterColumn> columns, std::span<const Quantity> quantities,
              const LiveRun* live) {
  json parameters = json::object();
  for (std::size_t i = 0; i < columns.size(); ++i)
    parameters[columns[i].name] = columns[i].integer() ? json(run.integers[i]) : json(run.numbers[i]);
  json results = json::object();
  for (std::size_t q = 0; q < quantities.size(); ++q)
    results[std::string(quantity_name(quantities[q]))] = {{"mean", run.mean[q]}, {"err", run.err[q]}};
  json j{{"id", run.id},
         {"study_id", run.study_id},
         {"label", label_of(run.spec_json)},
         {"status", run.status},
         {"parameters", parameters},
         {"N", run.N ? json(*run.N) : json(nullptr)},
         {"steps", run.steps ? json(*run.steps) : json(nullptr)},
         {"total_strain", run.total_strain},
         {"max_strain", run.max_strain},
         {"steady_state_start_strain", run.steady_state_start_strain},
         {"wall_shearing_s", run.wall_shearing_s},
         {"started", run.started},
         {"finished", run.finished},
         {"error", run.error},
         {"results", results},
         {"live", nullptr}};
  if (live) j["live"] = {{"strain", live->strain}, {"steady", live->steady}};
  return j;
}

}  // namespace

ApiResponse api_error(int status, std::string_view message) {
  return {status, body_text(json{{"error", std::string(message)}})};
}

StatusApi::StatusApi(const std::string& db_path, LiveSource live)
    : store_(db_path, {.busy_timeout = std::chrono::seconds(5), .read_only = true}), live_(std::move(live)) {}

ApiResponse StatusApi::answer(std::string_view endpoint, const ApiQuery& query) {
  try {
    // Under `serve` an answer follows from the database alone: it is kept until the database changes, so that
    // many pages polling the same views cost one computation per change. (Under `run --serve` the answers
    // carry the session's progress, which changes all the time.)
    std::string key(endpoint);
    for (const auto& [name, value] : query) key += "\n" + name + "=" + value;
    std::int64_t version = 0;
    if (!live_) {
      std::lock_guard lock(mutex_);
      version = data_version(store_);
      const auto kept = answers_.find(key);
      if (kept != answers_.end() && kept->second.data_version == version) return {200, kept->second.body};
    }
    const ApiResponse response = compute(endpoint, query);
    if (!live_ && response.status == 200) {
      std::lock_guard lock(mutex_);
      if (answers_.size() >= kKeptAnswers) answers_.clear();
      answers_[key] = {version, response.body};
    }
    return response;
  } catch (const std::exception& e) {
    // A store error (the file replaced, damaged, a busy timeout) is the server's, not the request's.
    return error(503, e.what());
  }
}

ApiResponse StatusApi::compute(std::string_view endpoint, const ApiQuery& query) {
  if (endpoint == "study") return study(query);
  if (endpoint == "runs") return runs(query);
  if (endpoint == "run") return run(query);
  if (endpoint == "transition") return transition(query);
  if (endpoint == "sensitivity") return sensitivity(query);
  if (endpoint == "quantities") return quantities(query);
  if (endpoint == "provenance") return provenance(query);
  return error(404, fmt::format("no endpoint /api/{} (endpoints: study, runs, run, transition, sensitivity, quantities, "
                                "provenance)",
                                endpoint));
}

ApiResponse StatusApi::study(const ApiQuery& query) {
  if (auto problem = query_problem(query, {"study"})) return error(400, *problem);
  std::optional<std::int64_t> only;
  if (auto text = value_of(query, "study")) {
    only = parse_id(*text);
    if (!only) return error(400, fmt::format("study: expected a positive study id, got '{}'", *text));
  }
  const std::optional<LiveStatus> live = live_ ? std::optional(live_()) : std::nullopt;
  std::vector<StudyStatus> studies;
  std::vector<StudyRow> rows;
  std::vector<StoredRun> runs;
  {
    std::lock_guard lock(mutex_);
    studies = store_.study_status();
    rows = store_.studies();
    runs = read_runs(store_, only, {});
  }
  const double throughput = live && live->elapsed_s > 0 ? live->done_particle_steps / live->elapsed_s : 0.0;
  if (only) std::erase_if(studies, [&](const StudyStatus& s) { return s.id != *only; });
  if (only && studies.empty()) return error(404, fmt::format("no study with id {}", *only));
  json list = json::array();
  for (const StudyStatus& s : studies) {
    json by_status = json::object();
    for (std::string_view status : {run_status::pending, run_status::running, run_status::interrupted, run_status::done,
                                    run_status::not_converged, run_status::failed})
      by_status[std::string(status)] = 0;
    json failures = json::array(), not_converged = json::array();
    double done = 0, left = 0, strain_fraction_sum = 0;
    std::int64_t total = 0, finished_runs = 0;
    for (const StoredRun& r : runs) {
      if (r.study_id != s.id || !finished(r) || !(r.max_strain > 0) || !std::isfinite(r.total_strain)) continue;
      strain_fraction_sum += std::min(1.0, r.total_strain / r.max_strain);
      ++finished_runs;
    }
    // The expected work left: each unfinished run taken to the share of max_strain that the study's finished runs
    // needed on average (the bound takes it to max_strain), or to the strain it has reached if that is beyond.
    const double strain_fraction = finished_runs ? strain_fraction_sum / static_cast<double>(finished_runs) : 1.0;
    double expected_left = 0;
    for (const StoredRun& r : runs) {
      if (r.study_id != s.id) continue;
      ++total;
      by_status[r.status] = by_status.value(r.status, 0) + 1;
      const LiveRun* now = live_run(live, r.id);
      const auto [d, l] = particle_steps(r, now ? std::optional(now->strain) : std::nullopt);
      done += d;
      left += l;
      if (l > 0 && r.max_strain > 0) {
        const double strain = now ? now->strain : std::isfinite(r.total_strain) ? r.total_strain : 0.0;
        const double to_go = r.max_strain - strain;
        if (to_go > 0) expected_left += l * std::max(0.0, strain_fraction * r.max_strain - strain) / to_go;
      }
      if (r.status == run_status::failed)
        failures.push_back({{"run_id", r.id}, {"label", label_of(r.spec_json)}, {"reason", r.error}});
      if (r.status == run_status::not_converged)
        not_converged.push_back({{"run_id", r.id}, {"label", label_of(r.spec_json)}, {"total_strain", r.total_strain}});
    }
    std::string description;
    for (const StudyRow& row : rows)
      if (row.id == s.id) {
        const json spec = json::parse(row.spec, nullptr, false);
        if (spec.is_object() && spec.contains("description") && spec["description"].is_string())
          description = spec["description"].get<std::string>();
      }
    json eta_expected = nullptr;
    if (throughput > 0 && left > 0) eta_expected = expected_left / throughput;
    list.push_back({{"id", s.id},
                    {"name", s.name},
                    {"description", description},
                    {"created", s.created},
                    {"code_version", s.code_version},
                    {"runs", total},
                    {"by_status", by_status},
                    {"particle_steps",
                     {{"done", done},
                      {"left", left},
                      {"expected_left", expected_left},
                      {"expected_from", {{"finished_runs", finished_runs}, {"strain_fraction", strain_fraction}}}}},
                    {"eta_expected_s", eta_expected},
                    {"failures", failures},
                    {"not_converged", not_converged}});
  }
  json document{{"database", std::filesystem::path(store_.path()).filename().string()},
                {"studies", list},
                {"live", nullptr}};
  if (live) {
    document["live"] = {{"elapsed_s", live->elapsed_s},
                        {"threads", live->threads},
                        {"busy", live->running.size()},
                        {"particle_steps_done", live->done_particle_steps},
                        {"particle_steps_left", live->left_particle_steps},
                        {"throughput", throughput},
                        {"eta_s", throughput > 0 ? json(live->left_particle_steps / throughput) : json(nullptr)}};
  }
  return {200, body_text(document)};
}

ApiResponse StatusApi::runs(const ApiQuery& query) {
  if (auto problem = query_problem(query, {"study", "quantities"})) return error(400, *problem);
  std::optional<std::int64_t> only;
  if (auto text = value_of(query, "study")) {
    only = parse_id(*text);
    if (!only) return error(400, fmt::format("study: expected a positive study id, got '{}'", *text));
  }
  // The key results, or with quantities=all every measured quantity (the explore view plots any of them).
  std::vector<Quantity> quantities = key_quantities();
  if (auto text = value_of(query, "quantities")) {
    if (*text != "all") return error(400, fmt::format("quantities: expected 'all', got '{}'", *text));
    quantities.clear();
    for (std::size_t q = 0; q < kQuantityCount; ++q) quantities.push_back(static_cast<Quantity>(q));
  }
  const std::optional<LiveStatus> live = live_ ? std::optional(live_()) : std::nullopt;
  std::vector<StoredRun> runs;
  {
    std::lock_guard lock(mutex_);
    if (only) {
      const std::vector<StudyStatus> studies = store_.study_status();
      if (std::none_of(studies.begin(), studies.end(), [&](const StudyStatus& s) { return s.id == *only; }))
        return error(404, fmt::format("no study with id {}", *only));
    }
    runs = read_runs(store_, only, quantities);
  }
  const std::vector<ParameterColumn> columns = parameter_column_list();
  json parameter_list = json::array();
  for (const ParameterColumn& c : columns)
    parameter_list.push_back({{"column", c.name},
                              {"key", c.parameter->key},
                              {"role", role_name(c.parameter->role)},
                              {"units", c.parameter->units},
                              {"meaning", c.parameter->meaning}});
  json quantity_list = json::array();
  for (Quantity q : quantities) quantity_list.push_back(quantity_name(q));
  json list = json::array();
  for (const StoredRun& r : runs) list.push_back(run_json(r, columns, quantities, live_run(live, r.id)));
  return {200, body_text(json{{"parameters", parameter_list}, {"quantities", quantity_list}, {"runs", list}})};
}

ApiResponse StatusApi::run(const ApiQuery& query) {
  if (auto problem = query_problem(query, {"id"})) return error(400, *problem);
  const auto text = value_of(query, "id");
  if (!text) return error(400, "id: a run id is required, e.g. /api/run?id=1");
  const auto id = parse_id(*text);
  if (!id) return error(400, fmt::format("id: expected a positive run id, got '{}'", *text));
  const std::optional<LiveStatus> live = live_ ? std::optional(live_()) : std::nullopt;
  std::optional<StoredRun> run;
  StoredSeries series;
  std::optional<Checkpoint> checkpoint;
  {
    std::lock_guard lock(mutex_);
    run = read_run(store_, *id, kSeriesQuantities);
    if (!run) return error(404, fmt::format("no run with id {}", *id));
    series = read_samples(store_, *id, kSeriesQuantities);
    // A run that has not finished has no samples rows yet; its last checkpoint holds the samples so far.
    if (series.strain.empty() && !finished(*run)) checkpoint = store_.load_checkpoint(*id);
  }
  std::string source = series.strain.empty() ? "none" : "samples";
  // A running run's samples from the session's memory reach its strain now; its checkpoint only the last one.
  const LiveRun* running = live_run(live, *id);
  std::vector<Sample> in_memory;
  if (running && running->samples) in_memory = running->samples();
  if (!in_memory.empty()) {
    checkpoint.reset();
    series.strain.clear();
    for (auto& values : series.values) values.clear();
    for (const Sample& s : in_memory) {
      series.strain.push_back(s.strain);
      for (std::size_t q = 0; q < kSeriesQuantities.size(); ++q) series.values[q].push_back(s[kSeriesQuantities[q]]);
    }
    source = "live";
  }
  if (checkpoint) {
    try {
      const RunCheckpoint state = RunCheckpoint::deserialize(
          std::string_view(reinterpret_cast<const char*>(checkpoint->state.data()), checkpoint->state.size()));
      for (const Sample& s : downsample(state.samples, kMaxSamplesPerRun)) {
        series.strain.push_back(s.strain);
        for (std::size_t q = 0; q < kSeriesQuantities.size(); ++q) series.values[q].push_back(s[kSeriesQuantities[q]]);
      }
      source = "checkpoint";
    } catch (const CheckpointError&) {
      source = "none";  // a damaged checkpoint: the run will start again from its packing
    }
  }
  json values = json::object();
  for (std::size_t q = 0; q < kSeriesQuantities.size(); ++q)
    values[std::string(quantity_name(kSeriesQuantities[q]))] = series.values[q];
  const std::vector<ParameterColumn> columns = parameter_column_list();
  json document{{"run", run_json(*run, columns, kSeriesQuantities, live_run(live, run->id))},
                {"series", {{"source", source}, {"strain", series.strain}, {"values", values}}}};
  return {200, body_text(document)};
}

ApiResponse StatusApi::transition(const ApiQuery& query) {
  if (auto problem = query_problem(query, {"study", "quantity"})) return error(400, *problem);
  const std::string quantity_text = value_of(query, "quantity").value_or("P");
  const std::optional<Quantity> quantity = quantity_from_name(quantity_text);
  if (!quantity) return error(400, fmt::format("quantity: unknown quantity '{}' (e.g. P, sigma_yy)", quantity_text));
  std::optional<std::int64_t> wanted;
  if (auto text = value_of(query, "study")) {
    wanted = parse_id(*text);
    if (!wanted) return error(400, fmt::format("study: expected a positive study id, got '{}'", *text));
  }
  const std::string kept_as = "transition/" + quantity_text;
  std::vector<GridPoint> points;
  std::int64_t version = 0;
  StudyRow study;
  {
    std::lock_guard lock(mutex_);
    if (std::optional<ApiResponse> refused = find_study(wanted, study, version)) return *refused;
    const auto kept = analyses_.find({study.id, kept_as});
    if (kept != analyses_.end() && kept->second.data_version == version) return {200, kept->second.body};
    points = grid_points(store_.finished_runs(study.name));
  }
  // The resampling runs outside the lock: other requests go on meanwhile.
  const CrossingOptions options;
  json families = json::array();
  for (const TransitionFamily& f : analyze_transition(points, *quantity, options))
    families.push_back(transition_family_json(f));
  const std::string body = body_text(json{{"study_id", study.id},
                                          {"study", study.name},
                                          {"quantity", quantity_text},
                                          {"points", points.size()},
                                          {"resamples", options.resamples},
                                          {"families", families}});
  std::lock_guard lock(mutex_);
  analyses_[{study.id, kept_as}] = {version, body};
  return {200, body};
}

ApiResponse StatusApi::sensitivity(const ApiQuery& query) {
  if (auto problem = query_problem(query, {"study"})) return error(400, *problem);
  std::optional<std::int64_t> wanted;
  if (auto text = value_of(query, "study")) {
    wanted = parse_id(*text);
    if (!wanted) return error(400, fmt::format("study: expected a positive study id, got '{}'", *text));
  }
  std::vector<GridPoint> points;
  std::int64_t version = 0;
  StudyRow study;
  {
    std::lock_guard lock(mutex_);
    if (std::optional<ApiResponse> refused = find_study(wanted, study, version)) return *refused;
    const auto kept = analyses_.find({study.id, "sensitivity"});
    if (kept != analyses_.end() && kept->second.data_version == version) return {200, kept->second.body};
    points = grid_points(store_.finished_runs(study.name));
  }
  const RunSpec reference = reference_point(study.base);
  const std::string body =
      body_text(sensitivity_study_json(study, reference, analyze_sensitivity(points, reference), points));
  std::lock_guard lock(mutex_);
  analyses_[{study.id, "sensitivity"}] = {version, body};
  return {200, body};
}

ApiResponse StatusApi::quantities(const ApiQuery& query) {
  if (auto problem = query_problem(query, {})) return error(400, *problem);
  json list = json::array();
  for (const QuantityInfo& q : kQuantities)
    list.push_back({{"name", q.name}, {"unit", q.unit}, {"description", q.description}});
  // The sensitivity indicators: a quantity's mean, or the share of a total held by one of its two parts.
  json indicators = json::array();
  for (const SensitivityIndicator& i : sensitivity_indicators()) {
    const std::string part(quantity_name(i.quantity));
    indicators.push_back(
        {{"name", i.name},
         {"unit", i.rest ? std::string("1") : std::string(kQuantities[static_cast<std::size_t>(i.quantity)].unit)},
         {"definition", i.rest ? fmt::format("share {0} / ({0} + {1}) of the run means", part, quantity_name(*i.rest))
                               : fmt::format("the mean of {}", part)}});
  }
  json parameters = json::array();
  for (const ParameterColumn& c : parameter_column_list())
    parameters.push_back({{"column", c.name},
                          {"key", c.parameter->key},
                          {"role", role_name(c.parameter->role)},
                          {"units", c.parameter->units},
                          {"meaning", c.parameter->meaning}});
  return {200, body_text(json{{"quantities", list}, {"indicators", indicators}, {"parameters", parameters}})};
}

ApiResponse StatusApi::provenance(const ApiQuery& query) {
  if (auto problem = query_problem(query, {"study"})) return error(400, *problem);
  std::optional<std::int64_t> wanted;
  if (auto text = value_of(query, "study")) {
    wanted = parse_id(*text);
    if (!wanted) return error(400, fmt::format("study: expected a positive study id, got '{}'", *text));
  }
  StudyRow study;
  std::int64_t version = 0;
  std::vector<StudyStatus> statuses;
  std::vector<RunAttemptRow> attempts;
  {
    std::lock_guard lock(mutex_);
    if (std::optional<ApiResponse> refused = find_study(wanted, study, version)) return *refused;
    statuses = store_.study_status();
    attempts = read_attempts(store_, study.id);
  }
  json builds = json::array();
  for (const StudyStatus& s : statuses)
    if (s.id == study.id)
      for (const BuildRow& b : s.builds)
        builds.push_back({{"id", b.id},
                          {"version", b.version},
                          {"source", b.source},
                          {"compiler", b.compiler},
                          {"march", b.march},
                          {"build_type", b.build_type},
                          {"runs", b.runs}});
  json list = json::array();
  for (const RunAttemptRow& a : attempts)
    list.push_back({{"run_id", a.run_id},
                    {"attempt", a.attempt},
                    {"build_id", a.build_id},
                    {"host", a.host},
                    {"started", a.started},
                    {"ended", a.ended.empty() ? json(nullptr) : json(a.ended)}});
  const json spec = json::parse(study.spec, nullptr, false);
  return {200, body_text(json{{"study_id", study.id},
                              {"study", study.name},
                              {"spec", spec.is_discarded() ? json(nullptr) : spec},
                              {"builds", builds},
                              {"attempts", list}})};
}

std::optional<ApiResponse> StatusApi::find_study(std::optional<std::int64_t> wanted, StudyRow& study,
                                                 std::int64_t& version) {
  const std::vector<StudyRow> studies = store_.studies();
  if (studies.empty()) return error(404, "the database holds no study");
  const auto it =
      std::find_if(studies.begin(), studies.end(), [&](const StudyRow& s) { return !wanted || s.id == *wanted; });
  if (it == studies.end()) return error(404, fmt::format("no study with id {}", *wanted));
  study = *it;
  version = data_version(store_);
  return std::nullopt;
}

}  // namespace shearstudy
