// Study files: validation (every rule of schemas/study.schema.json, plus the cross-key rules the schema cannot
// state) and grid expansion into RunSpecs, driven by the run-parameter table (engine/study/parameters.h).
// Reading the file is study_file.cpp; one value's check is value_rules.h; one run's JSON is run_spec_json.cpp.
#include "engine/study/study.h"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdint>
#include <limits>
#include <string_view>
#include <unordered_set>
#include <utility>

#include <fmt/format.h>

#include "engine/study/value_rules.h"

namespace shearstudy {
namespace {

using namespace study_values;

// ---------------------------------------------------------------------------------------------------------
// The keys: the rows of run_parameters() that a study file may write.

const RunParameter* find_rule(std::string_view key) {
  const RunParameter* p = find_parameter(key);
  return p && p->in_study_file ? p : nullptr;
}


const std::vector<std::string_view> kTopLevelKeys = {"$schema", "name", "description", "base", "grids", "replicas"};

// Names a researcher may reach for: each parameter's aliases, and near-misses of the top-level keys.
std::vector<std::pair<std::string_view, std::string_view>> aliases() {
  std::vector<std::pair<std::string_view, std::string_view>> out = {{"replica", "replicas"}, {"grid", "grids"}};
  for (const RunParameter& p : run_parameters())
    for (std::string_view alias : p.aliases)
      if (!alias.empty()) out.emplace_back(alias, p.key);
  return out;
}

std::string lower(std::string_view s) {
  std::string out(s);
  for (char& c : out) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return out;
}

// Optimal string alignment distance: insertions, deletions, substitutions and adjacent transpositions.
std::size_t edit_distance(std::string_view a, std::string_view b) {
  std::vector<std::vector<std::size_t>> d(a.size() + 1, std::vector<std::size_t>(b.size() + 1));
  for (std::size_t i = 0; i <= a.size(); ++i) d[i][0] = i;
  for (std::size_t j = 0; j <= b.size(); ++j) d[0][j] = j;
  for (std::size_t i = 1; i <= a.size(); ++i)
    for (std::size_t j = 1; j <= b.size(); ++j) {
      const std::size_t cost = a[i - 1] == b[j - 1] ? 0 : 1;
      d[i][j] = std::min({d[i - 1][j] + 1, d[i][j - 1] + 1, d[i - 1][j - 1] + cost});
      if (i > 1 && j > 1 && a[i - 1] == b[j - 2] && a[i - 2] == b[j - 1])
        d[i][j] = std::min(d[i][j], d[i - 2][j - 2] + 1);
    }
  return d[a.size()][b.size()];
}

// The known key an unknown one obviously meant, if any: an alias, a difference of case only, or a small
// edit distance (none for keys of one or two letters, where every key is near every other).
std::optional<std::string_view> closest_key(std::string_view unknown, const std::vector<std::string_view>& known) {
  const std::string u = lower(unknown);
  for (const auto& [alias, key] : aliases())
    if (u == alias && std::find(known.begin(), known.end(), key) != known.end()) return key;
  for (std::string_view key : known)
    if (lower(key) == u) return key;
  const std::size_t allowed = u.size() <= 2 ? 0 : u.size() <= 5 ? 1 : 2;
  std::optional<std::string_view> best;
  std::size_t best_distance = allowed + 1;
  for (std::string_view key : known) {
    const std::size_t distance = edit_distance(u, lower(key));
    if (distance < best_distance) {
      best = key;
      best_distance = distance;
    }
  }
  return best;
}

std::string join(const std::vector<std::string_view>& keys) {
  std::string out;
  for (std::string_view key : keys) out += (out.empty() ? "" : ", ") + std::string(key);
  return out;
}


// ---------------------------------------------------------------------------------------------------------
// The document.

struct Grid {
  std::size_t index = 0;  // in "grids"
  std::vector<std::pair<const RunParameter*, std::vector<json>>> lists;  // in key order
  bool valid = true;
};

enum class Level { Top, Base, Grid };

std::string unknown_key_message(std::string_view key, Level level, const std::vector<std::string_view>& known) {
  if (auto suggestion = closest_key(key, known))
    return fmt::format("unknown key; did you mean \"{}\"?", *suggestion);
  const bool is_top = std::find(kTopLevelKeys.begin(), kTopLevelKeys.end(), key) != kTopLevelKeys.end();
  if (level != Level::Top && is_top)
    return fmt::format("unknown key; \"{}\" belongs at the top level of the file", key);
  if (level == Level::Top && find_rule(key))
    return fmt::format("unknown key; \"{}\" belongs in \"base\" (or in a grid)", key);
  return fmt::format("unknown key; expected one of: {}", join(known));
}

std::vector<std::string_view> base_key_views() {
  std::vector<std::string_view> keys;
  for (const RunParameter& rule : run_parameters())
    if (rule.in_study_file) keys.push_back(rule.key);
  return keys;
}
std::vector<std::string_view> grid_key_views() {
  std::vector<std::string_view> keys;
  for (const RunParameter& rule : run_parameters())
    if (rule.in_study_file && rule.gridded) keys.push_back(rule.key);
  return keys;
}

// A valid value's identity for finding repeats: numbers by their double (-0.0 is 0.0), boxes side by side.
std::string value_identity(const json& v) {
  if (v.is_number()) return fmt::format("{}", as_double(v));
  if (v.is_array()) {
    std::string out;
    for (const json& side : v) out += value_identity(side) + ",";
    return out;
  }
  return v.dump();
}

bool valid_name(const std::string& name) {
  constexpr std::size_t kMaxNameLength = 128;
  if (name.empty() || name.size() > kMaxNameLength) return false;
  auto word = [](char c) { return (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') || c == '_'; };
  if (!word(name.front())) return false;
  return std::all_of(name.begin(), name.end(), [&](char c) { return word(c) || c == '.' || c == '-'; });
}

void check_grid(Checker& checker, const json& grid, std::size_t g, Grid& out) {
  const std::string path = pointer("/grids", g);
  out.index = g;
  if (!grid.is_object()) {
    checker.error(path, "expected an object mapping keys to value lists, e.g. {\"C\": [0.5, 0.6]}, got " + shown(grid));
    out.valid = false;
    return;
  }
  if (grid.empty()) {
    checker.error(path, "expected at least one key (to run the base point alone, leave \"grids\" out)");
    out.valid = false;
    return;
  }
  for (const auto& [key, list] : grid.items()) {
    const std::string key_path = pointer(path, key);
    const RunParameter* rule = find_rule(key);
    if (rule && !rule->gridded) {
      checker.error(key_path, fmt::format("\"{}\" cannot be gridded: {}", key, rule->not_gridded_reason));
      out.valid = false;
      continue;
    }
    if (!rule) {
      checker.error(key_path, unknown_key_message(key, Level::Grid, grid_key_views()));
      out.valid = false;
      continue;
    }
    if (!list.is_array() || list.empty()) {
      std::string message = "expected a non-empty array of values, got " + shown(list);
      Checker quiet;
      if (!list.is_array() && quiet.check_value(*rule, list, key_path))
        message += fmt::format("; write [{}] for a single value", shown(list));
      checker.error(key_path, std::move(message));
      out.valid = false;
      continue;
    }
    bool list_ok = true;
    // Repeats are found by value (1 and 1.0 are one value, as JSON compares them) in one pass over the list.
    std::unordered_map<std::string, std::size_t> first_index;
    for (std::size_t i = 0; i < list.size(); ++i) {
      list_ok = checker.check_value(*rule, list[i], pointer(key_path, i)) && list_ok;
      const auto [seen, inserted] = first_index.emplace(value_identity(list[i]), i);
      if (inserted) continue;
      std::string message = fmt::format("expected values that are all different; {} repeats {}", shown(list[i]),
                                        pointer(key_path, seen->second));
      if (rule->kind == ParameterKind::Box && list.size() == 3 && list[0].is_number() && list[1].is_number() &&
          list[2].is_number())
        message += fmt::format(" (for one box of sides {} x {} x {}, write [[{}, {}, {}]])", shown(list[0]),
                               shown(list[1]), shown(list[2]), shown(list[0]), shown(list[1]), shown(list[2]));
      checker.error(pointer(key_path, i), std::move(message));
      list_ok = false;
    }
    out.valid = out.valid && list_ok;
    out.lists.emplace_back(rule, std::vector<json>(list.begin(), list.end()));
  }
  auto rank = [&](const RunParameter* r) { return r - run_parameters().data(); };
  std::sort(out.lists.begin(), out.lists.end(), [&](const auto& a, const auto& b) { return rank(a.first) < rank(b.first); });
}

// The rule the schema cannot state: at every point max_strain >= min_strain. Within one grid the two vary
// independently, so some point breaks it exactly when the smallest max_strain is below the largest min_strain.
void check_strain_range(Checker& checker, const std::vector<Grid>& grids, const json& base_max, const json& base_min) {
  auto gridded = [](const Grid& grid, std::string_view key) -> const std::vector<json>* {
    for (const auto& [rule, list] : grid.lists)
      if (rule->key == key) return &list;
    return nullptr;
  };
  auto by_value = [](const json& a, const json& b) { return a.get<double>() < b.get<double>(); };
  if (grids.empty()) {
    if (base_max.get<double>() < base_min.get<double>())
      checker.error("/base/max_strain", fmt::format("expected a number >= min_strain ({}), got {}",
                                                    shown(base_min), shown(base_max)));
    return;
  }
  bool base_reported = false;
  for (const Grid& grid : grids) {
    if (!grid.valid) continue;
    const std::vector<json>* max_list = gridded(grid, "max_strain");
    const std::vector<json>* min_list = gridded(grid, "min_strain");
    const std::vector<json> maxs = max_list ? *max_list : std::vector<json>{base_max};
    const std::vector<json> mins = min_list ? *min_list : std::vector<json>{base_min};
    const auto lowest_max = std::min_element(maxs.begin(), maxs.end(), by_value);
    const auto highest_min = std::max_element(mins.begin(), mins.end(), by_value);
    if (lowest_max->get<double>() >= highest_min->get<double>()) continue;
    if (!max_list && !min_list) {
      if (!base_reported)
        checker.error("/base/max_strain", fmt::format("expected a number >= min_strain ({}), got {}",
                                                      shown(base_min), shown(base_max)));
      base_reported = true;
      continue;
    }
    // Point at the grid value that makes the bad point.
    const std::string grid_path = pointer("/grids", grid.index);
    const std::string path =
        max_list   ? pointer(pointer(grid_path, "max_strain"), static_cast<std::size_t>(lowest_max - maxs.begin()))
                   : pointer(pointer(grid_path, "min_strain"), static_cast<std::size_t>(highest_min - mins.begin()));
    checker.error(path, fmt::format("max_strain {} is below min_strain {} at a point of this grid; every run needs "
                                    "max_strain >= min_strain",
                                    shown(*lowest_max), shown(*highest_min)));
  }
}

std::size_t saturating_mul(std::size_t a, std::size_t b) {
  if (a != 0 && b > std::numeric_limits<std::size_t>::max() / a) return std::numeric_limits<std::size_t>::max();
  return a * b;
}
std::size_t saturating_add(std::size_t a, std::size_t b) {
  return b > std::numeric_limits<std::size_t>::max() - a ? std::numeric_limits<std::size_t>::max() : a + b;
}

struct RunSpecHash {
  const std::vector<RunSpec>* points;
  std::size_t operator()(std::size_t i) const { return run_spec_hash((*points)[i]); }
};
struct RunSpecEqual {
  const std::vector<RunSpec>* points;
  bool operator()(std::size_t a, std::size_t b) const { return same_run_spec((*points)[a], (*points)[b]); }
};

}  // namespace

// -----------------------------------------------------------------------------------------------------------

std::string StudyError::to_string() const { return (path.empty() ? "(document)" : path) + ": " + message; }

const std::vector<std::string>& study_base_keys() {
  static const std::vector<std::string> keys = [] {
    std::vector<std::string> out;
    for (std::string_view key : base_key_views()) out.emplace_back(key);
    return out;
  }();
  return keys;
}

const std::vector<std::string>& study_grid_keys() {
  static const std::vector<std::string> keys = [] {
    std::vector<std::string> out;
    for (std::string_view key : grid_key_views()) out.emplace_back(key);
    return out;
  }();
  return keys;
}

StudyParseResult parse_study(const json& document) {
  StudyParseResult result;
  Checker checker;
  if (!document.is_object()) {
    result.errors.push_back({"", "expected a JSON object with at least a \"name\", got " + shown(document)});
    return result;
  }

  Study study;
  RunSpec base_point;
  const RunSpec defaults;
  json base_max = value_of(defaults, *find_rule("max_strain"));
  json base_min = value_of(defaults, *find_rule("min_strain"));
  bool strains_valid = true;
  std::vector<Grid> grids;
  bool replicas_valid = true;

  for (const auto& [key, value] : document.items()) {
    const std::string path = pointer("", key);
    if (key == "$schema") {
      if (!value.is_string()) checker.error(path, "expected a string (the schema's URI), got " + shown(value));
    } else if (key == "name") {
      if (!value.is_string() || !valid_name(value.get<std::string>()))
        checker.error(path, "expected a non-empty string of at most 128 characters from [A-Za-z0-9_.-], "
                            "starting with a letter, digit or underscore, got " + shown(value));
      else
        study.name = value.get<std::string>();
    } else if (key == "description") {
      if (!value.is_string()) checker.error(path, "expected a string, got " + shown(value));
      else study.description = value.get<std::string>();
    } else if (key == "replicas") {
      const RunParameter rule{.key = "replicas", .kind = ParameterKind::Integer, .lower = Bound{1, true},
                              .upper = Bound{kMaxReplicas, true}, .gridded = false};
      if (checker.check_number(rule, value, path, Checker::expected(rule)))
        study.replicas = static_cast<int>(value.get<double>());
      else
        replicas_valid = false;
    } else if (key == "base") {
      if (!value.is_object()) {
        checker.error(path, "expected an object of base settings, e.g. {\"C\": 0.6}, got " + shown(value));
        strains_valid = false;
        continue;
      }
      for (const auto& [base_key, base_value] : value.items()) {
        const std::string base_path = pointer(path, base_key);
        const RunParameter* rule = find_rule(base_key);
        if (!rule) {
          checker.error(base_path, unknown_key_message(base_key, Level::Base, base_key_views()));
          continue;
        }
        if (!checker.check_value(*rule, base_value, base_path)) {
          if (rule->key == "max_strain" || rule->key == "min_strain") strains_valid = false;
          continue;
        }
        apply_value(base_point, *rule, base_value);
        if (rule->key == "max_strain") base_max = base_value;
        if (rule->key == "min_strain") base_min = base_value;
      }
    } else if (key == "grids") {
      if (!value.is_array()) {
        checker.error(path, "expected an array of grids, e.g. [{\"C\": [0.5, 0.6]}], got " + shown(value));
        continue;
      }
      for (std::size_t g = 0; g < value.size(); ++g) {
        Grid grid;
        check_grid(checker, value[g], g, grid);
        grids.push_back(std::move(grid));
      }
    } else {
      checker.error(path, unknown_key_message(key, Level::Top, kTopLevelKeys));
    }
  }
  if (!document.contains("name"))
    checker.error("/name", "required key is missing: the study's name, from [A-Za-z0-9_.-]");
  if (strains_valid) check_strain_range(checker, grids, base_max, base_min);

  // Count before expanding, so that a runaway grid is refused rather than expanded.
  std::size_t point_bound = grids.empty() ? 1 : 0;
  for (const Grid& grid : grids) {
    std::size_t product = 1;
    for (const auto& [rule, list] : grid.lists) product = saturating_mul(product, list.size());
    if (!grid.lists.empty()) point_bound = saturating_add(point_bound, product);
  }
  const std::size_t run_bound = saturating_mul(point_bound, replicas_valid ? study.replicas : 1);
  if (run_bound > kMaxStudyRuns)
    checker.error("/grids", fmt::format("the study expands to {} runs before duplicates are removed; at most {} "
                                        "are supported: split it into several studies",
                                        run_bound == std::numeric_limits<std::size_t>::max() ? std::string("over 2^64")
                                                                                             : std::to_string(run_bound),
                                        kMaxStudyRuns));

  result.errors = std::move(checker.errors());
  if (!result.errors.empty()) return result;

  // Points: the base alone, or each grid's Cartesian product in odometer order (last key fastest).
  std::vector<RunSpec> points;
  std::unordered_set<std::size_t, RunSpecHash, RunSpecEqual> seen(16, RunSpecHash{&points}, RunSpecEqual{&points});
  auto add_point = [&](RunSpec point) {
    points.push_back(point);
    if (!seen.insert(points.size() - 1).second) points.pop_back();
  };
  if (grids.empty()) add_point(base_point);
  for (const Grid& grid : grids) {
    std::vector<std::size_t> index(grid.lists.size(), 0);
    while (true) {
      RunSpec point = base_point;
      for (std::size_t k = 0; k < grid.lists.size(); ++k)
        apply_value(point, *grid.lists[k].first, grid.lists[k].second[index[k]]);
      add_point(point);
      std::size_t k = grid.lists.size();
      while (k > 0 && ++index[k - 1] == grid.lists[k - 1].second.size()) index[--k] = 0;
      if (k == 0) break;
    }
  }
  // What the parameters imply together (step and sample counts, the time step): checked per point, since a
  // grid's extremes need not meet at one point. The first few offenders are named.
  {
    constexpr std::size_t kMaxReported = 3;
    std::size_t bad = 0;
    for (const RunSpec& point : points) {
      const std::optional<std::string> problem = run_limits_problem(point);
      if (!problem) continue;
      if (++bad <= kMaxReported)
        result.errors.push_back({grids.empty() ? "/base" : "/grids",
                                 fmt::format("the point {} cannot be run: {}", describe_run(point), *problem)});
    }
    if (bad > kMaxReported)
      result.errors.push_back({grids.empty() ? "/base" : "/grids",
                               fmt::format("and {} more points that cannot be run", bad - kMaxReported)});
    if (bad > 0) return result;
  }
  study.point_count = points.size();
  study.runs.reserve(points.size() * static_cast<std::size_t>(study.replicas));
  for (const RunSpec& point : points)
    for (int r = 0; r < study.replicas; ++r) {
      RunSpec run = point;
      run.replica = r;
      run.scene.seed = base_point.scene.seed + static_cast<std::uint64_t>(r);  // wraps mod 2^64
      study.runs.push_back(run);
    }

  study.base = run_spec_to_json(base_point);
  study.base.erase("replica");
  study.spec = json::object();
  study.spec["name"] = study.name;
  study.spec["description"] = study.description;
  study.spec["base"] = document.value("base", json::object());
  study.spec["grids"] = document.value("grids", json::array());
  study.spec["replicas"] = study.replicas;
  result.study = std::move(study);
  return result;
}

}  // namespace shearstudy
