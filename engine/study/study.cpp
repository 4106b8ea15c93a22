// Study files: validation (every rule of schemas/study.schema.json, plus the cross-key rules the schema cannot
// state), grid expansion into RunSpecs, and the RunSpec <-> JSON mapping, all driven by the run-parameter
// table (engine/study/parameters.h).
#include "engine/study/study.h"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstring>
#include <array>
#include <cctype>
#include <cmath>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <functional>
#include <iterator>
#include <limits>
#include <numbers>
#include <stdexcept>
#include <string_view>
#include <tuple>
#include <type_traits>
#include <unordered_set>
#include <utility>

#include <set>
#include <stdexcept>

#include <fmt/format.h>

#include "sim/packing.h"

namespace shearstudy {
namespace {

using json = nlohmann::json;

std::string shown(const json& value) {
  constexpr std::size_t kMaxShown = 60;
  std::string text = value.is_number_float() ? compact_number(value.get<double>()) : value.dump();
  if (text.size() > kMaxShown) text = text.substr(0, kMaxShown - 3) + "...";
  return text;
}

std::string pointer(const std::string& parent, std::string_view key) {
  std::string escaped;
  for (char c : key) {
    if (c == '~') escaped += "~0";
    else if (c == '/') escaped += "~1";
    else escaped += c;
  }
  return parent + "/" + escaped;
}
std::string pointer(const std::string& parent, std::size_t index) { return parent + "/" + std::to_string(index); }

// ---------------------------------------------------------------------------------------------------------
// The keys: the rows of run_parameters() that a study file may write.

const RunParameter* find_rule(std::string_view key) {
  const RunParameter* p = find_parameter(key);
  return p && p->in_study_file ? p : nullptr;
}

constexpr double kIntMax = static_cast<double>(std::numeric_limits<int>::max());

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
// Value checks. Each appends its errors and returns whether the value was valid.

class Checker {
 public:
  void error(std::string path, std::string message) { errors_.push_back({std::move(path), std::move(message)}); }
  std::vector<StudyError>& errors() { return errors_; }

  static std::string describe_range(const RunParameter& rule) {
    // kPositiveNormal reads as "> 0": its subnormal gap gets a hint of its own.
    auto lo = rule.lower;
    if (lo && lo->value == kPositiveNormal.value) lo = Bound{0, false};
    const auto& hi = rule.upper;
    // Bounds in full ("in [1, 1000]"), not compacted as values are.
    if (lo && hi)
      return fmt::format("in {}{}, {}{}", lo->inclusive ? "[" : "(", lo->value, hi->value, hi->inclusive ? "]" : ")");
    if (lo) return fmt::format("{} {}", lo->inclusive ? ">=" : ">", lo->value);
    if (hi) return fmt::format("{} {}", hi->inclusive ? "<=" : "<", hi->value);
    return "";
  }

  static bool in_range(const RunParameter& rule, double v) {
    if (rule.lower && (rule.lower->inclusive ? v < rule.lower->value : v <= rule.lower->value)) return false;
    if (rule.upper && (rule.upper->inclusive ? v > rule.upper->value : v >= rule.upper->value)) return false;
    return true;
  }

  static std::string expected(const RunParameter& rule) {
    switch (rule.kind) {
      case ParameterKind::Number: return "a number " + describe_range(rule);
      case ParameterKind::Integer: return "an integer " + describe_range(rule);
      case ParameterKind::Seed: return "a non-negative integer below 2^64";
      case ParameterKind::Box:
        return fmt::format("a number {0} (a cube, in mean diameters) or an array [a, b, c] of numbers {0}",
                           describe_range(rule));
      case ParameterKind::Boolean: return "true or false";
    }
    return "";
  }

  // JSON Schema's "integer": any number with a zero fractional part, so 50.0 and 5e1 are integers too.
  static bool is_integral(const json& v) {
    if (v.is_number_integer()) return true;
    if (!v.is_number_float()) return false;
    const double d = v.get<double>();
    return std::isfinite(d) && d == std::floor(d);
  }

  bool check_number(const RunParameter& rule, const json& v, const std::string& path, std::string_view what) {
    const bool type_ok = rule.kind == ParameterKind::Integer ? is_integral(v) : v.is_number();
    if (!type_ok || !std::isfinite(v.get<double>()) || !in_range(rule, v.get<double>())) {
      std::string message = fmt::format("expected {}, got {}", what, shown(v));
      const double d = type_ok ? v.get<double>() : 0.0;
      const bool too_low = rule.lower && (rule.lower->inclusive ? d < rule.lower->value : d <= rule.lower->value);
      const bool subnormal = type_ok && d > 0 && d < kPositiveNormal.value;
      const std::string_view hint = !type_ok    ? ""
                                    : subnormal ? "a subnormal number: positive values must be at least "
                                                  "2.2250738585072014e-308, the smallest normal double"
                                    : too_low   ? rule.low_hint
                                                : rule.high_hint;
      if (!hint.empty()) message += fmt::format(" ({})", hint);
      error(path, std::move(message));
      return false;
    }
    return true;
  }

  bool check_value(const RunParameter& rule, const json& v, const std::string& path) {
    switch (rule.kind) {
      case ParameterKind::Number:
      case ParameterKind::Integer: return check_number(rule, v, path, expected(rule));
      case ParameterKind::Seed: {
        bool ok = v.is_number_unsigned() || (v.is_number_integer() && v.get<std::int64_t>() >= 0);
        if (!ok && is_integral(v)) {
          const double d = v.get<double>();
          ok = d >= 0 && d < 18446744073709551616.0;  // 2^64
        }
        if (!ok) error(path, fmt::format("expected {}, got {}", expected(rule), shown(v)));
        return ok;
      }
      case ParameterKind::Box: {
        if (v.is_number()) return check_number(rule, v, path, expected(rule));
        if (v.is_array() && v.size() == 3) {
          bool ok = true;
          for (std::size_t i = 0; i < 3; ++i)
            ok = check_number(rule, v[i], pointer(path, i), "a box side: a number " + describe_range(rule)) && ok;
          return ok;
        }
        error(path, fmt::format("expected {}, got {}", expected(rule), shown(v)));
        return false;
      }
      case ParameterKind::Boolean:
        if (v.is_boolean()) return true;
        error(path, fmt::format("expected {}, got {}", expected(rule), shown(v)));
        return false;
    }
    return false;
  }

 private:
  std::vector<StudyError> errors_;
};

double as_double(const json& v) { return v.get<double>() + 0.0; }  // + 0.0 turns -0.0 into 0.0

// Sets the field of a RunSpec that a (validated) study value names.
void apply_value(RunSpec& run, const RunParameter& rule, const json& v) {
  std::visit(
      [&](auto* field) {
        using T = std::remove_pointer_t<decltype(field)>;
        if constexpr (std::is_same_v<T, double>) *field = as_double(v);
        else if constexpr (std::is_same_v<T, int>) *field = static_cast<int>(v.get<double>());
        else if constexpr (std::is_same_v<T, std::uint64_t>)
          *field = v.is_number_float() ? static_cast<std::uint64_t>(v.get<double>()) : v.get<std::uint64_t>();
        else if constexpr (std::is_same_v<T, bool>) *field = v.get<bool>();
        else if (v.is_number()) *field = {as_double(v), as_double(v), as_double(v)};
        else *field = {as_double(v[0]), as_double(v[1]), as_double(v[2])};
      },
      rule.field(run));
}

json value_of(const RunSpec& run, const RunParameter& rule) {
  RunSpec copy = run;
  return std::visit([](auto* field) { return json(*field); }, rule.field(copy));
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

namespace {

// The largest study file read: a study is a few kilobytes; this bounds what a mistaken path (a log, a device,
// /dev/zero) can make the parser hold.
constexpr std::size_t kMaxStudyFileBytes = std::size_t{16} << 20;

// The text of a study file, or why it cannot be read. The file is opened with O_NONBLOCK, so that a FIFO is
// refused rather than waited on, and must be a regular file of at most kMaxStudyFileBytes.
std::optional<std::string> read_study_text(const std::string& path, std::string& text) {
  const auto cannot = [&](const std::string& why) { return fmt::format("cannot read study file \"{}\": {}", path, why); };
  const int fd = ::open(path.c_str(), O_RDONLY | O_NONBLOCK | O_CLOEXEC | O_NOCTTY);
  if (fd < 0) {
    switch (errno) {
      case ENOENT: {
        struct stat link {};
        if (::lstat(path.c_str(), &link) == 0 && S_ISLNK(link.st_mode))
          return cannot("it is a symbolic link to a file that does not exist");
        return cannot("no such file");
      }
      case ELOOP: return cannot("its symbolic links form a loop (or are nested too deep)");
      case EACCES: return cannot("permission denied");
      case ENOTDIR: return cannot("a component of the path is not a directory");
      case EISDIR: return cannot("it is a directory");
      default: return cannot(std::strerror(errno));
    }
  }
  struct Closer {
    int fd;
    ~Closer() { ::close(fd); }
  } closer{fd};
  struct stat info {};
  if (::fstat(fd, &info) != 0) return cannot(std::strerror(errno));
  if (S_ISDIR(info.st_mode)) return cannot("it is a directory");
  if (!S_ISREG(info.st_mode))
    return cannot(S_ISFIFO(info.st_mode)  ? "it is a FIFO, not a regular file"
                  : S_ISCHR(info.st_mode) ? "it is a character device, not a regular file"
                  : S_ISBLK(info.st_mode) ? "it is a block device, not a regular file"
                  : S_ISSOCK(info.st_mode) ? "it is a socket, not a regular file"
                                           : "it is not a regular file");
  const auto too_large = [&] {
    return cannot(fmt::format("it is larger than {} MiB, the most a study file may hold", kMaxStudyFileBytes >> 20));
  };
  if (static_cast<std::uintmax_t>(info.st_size) > kMaxStudyFileBytes) return too_large();
  // Read to the end, not to st_size: the file may grow while it is read, and /proc files report size 0.
  text.clear();
  char buffer[65536];
  for (;;) {
    const ssize_t n = ::read(fd, buffer, sizeof buffer);
    if (n < 0 && errno == EINTR) continue;
    if (n < 0) return cannot(std::strerror(errno));
    if (n == 0) break;
    text.append(buffer, static_cast<std::size_t>(n));
    if (text.size() > kMaxStudyFileBytes) return too_large();
  }
  return std::nullopt;
}

}  // namespace

StudyParseResult load_study_file(const std::string& path) {
  StudyParseResult result;
  std::string text;
  if (const auto problem = read_study_text(path, text)) {
    result.errors.push_back({"", *problem});
    return result;
  }
  json document;
  // While parsing: refuse a key that appears twice in one object (nlohmann would keep the last silently) and
  // nesting deeper than any study needs (a pathological file would otherwise exhaust the stack later).
  constexpr std::size_t kMaxDepth = 64;
  struct Frame {
    bool object;
    std::string path;
    std::set<std::string> keys;
    std::string last_key;
    std::size_t elements = 0;
  };
  std::vector<Frame> frames;
  std::optional<StudyError> structure_error;
  const json::parser_callback_t check_structure = [&](int, json::parse_event_t event, json& parsed) {
    using E = json::parse_event_t;
    if (structure_error) return false;
    switch (event) {
      case E::object_start:
      case E::array_start: {
        std::string path;
        if (!frames.empty())
          path = frames.back().object ? pointer(frames.back().path, frames.back().last_key)
                                      : pointer(frames.back().path, frames.back().elements);
        if (frames.size() >= kMaxDepth) {
          structure_error = StudyError{"", fmt::format("nested deeper than {} levels", kMaxDepth)};
          throw std::length_error("too deep");
        }
        frames.push_back({event == E::object_start, path, {}, {}, 0});
        return true;
      }
      case E::key: {
        Frame& frame = frames.back();
        const std::string key = parsed.get<std::string>();
        if (!frame.keys.insert(key).second) {
          structure_error = StudyError{pointer(frame.path, key), "the key appears twice in this object"};
          throw std::length_error("duplicate key");
        }
        frame.last_key = key;
        return true;
      }
      case E::object_end:
      case E::array_end:
        frames.pop_back();
        if (!frames.empty() && !frames.back().object) ++frames.back().elements;
        return true;
      case E::value:
        if (!frames.empty() && !frames.back().object) ++frames.back().elements;
        return true;
    }
    return true;
  };
  try {
    document = json::parse(text, check_structure);
  } catch (const std::length_error&) {
    if (structure_error && structure_error->message.starts_with("nested"))
      structure_error->message = fmt::format("invalid JSON in \"{}\": {}", path, structure_error->message);
    result.errors.push_back(*structure_error);
    return result;
  } catch (const json::exception& e) {
    // Drop nlohmann's "[json.exception.parse_error.101] " tag; keep "parse error at line L, column C: ...".
    std::string what = e.what();
    if (const auto tag_end = what.find("] "); what.starts_with("[json.exception.") && tag_end != std::string::npos)
      what = what.substr(tag_end + 2);
    result.errors.push_back({"", fmt::format("invalid JSON in \"{}\": {}", path, what)});
    return result;
  }
  return parse_study(document);
}

double estimated_particle_count(const SceneParams& scene) { return static_cast<double>(particle_count(scene)); }

double estimated_cost(const RunSpec& run) {
  return estimated_particle_count(run.scene) * steps_per_unit_strain(run.scene) * run.steady.max_strain;
}

std::string describe_run(const RunSpec& run) {
  const SceneParams& s = run.scene;
  const std::string box = s.box[0] == s.box[1] && s.box[1] == s.box[2]
                              ? compact_number(s.box[0])
                              : fmt::format("{}x{}x{}", compact_number(s.box[0]), compact_number(s.box[1]),
                                            compact_number(s.box[2]));
  std::string line = fmt::format("C={} K*={} e={} mu={} n_dt={} box={} seed={}", compact_number(s.volume_fraction),
                                 compact_number(s.kstar), compact_number(s.restitution), compact_number(s.friction),
                                 s.steps_per_contact, box, s.seed);
  const RunSpec defaults;
  for (const RunParameter& rule : run_parameters()) {
    if (rule.kind != ParameterKind::Number || rule.key == "C" || rule.key == "kstar" || rule.key == "e" || rule.key == "mu")
      continue;
    const json value = value_of(run, rule);
    if (value != value_of(defaults, rule)) line += fmt::format(" {}={}", rule.key, compact_number(value.get<double>()));
  }
  if (run.replica != 0) line += fmt::format(" replica={}", run.replica);
  return line;
}

std::optional<std::string> set_parameter_from_json(RunSpec& run, const RunParameter& parameter, const json& value) {
  Checker checker;
  if (checker.check_value(parameter, value, "")) {
    apply_value(run, parameter, value);
    return std::nullopt;
  }
  return checker.errors().front().message;
}

std::optional<std::string> run_spec_problem(const RunSpec& run, std::optional<double> strain) {
  if (!strain && run.steady.max_strain < run.steady.min_strain)
    return fmt::format("max_strain {} is below min_strain {}", compact_number(run.steady.max_strain),
                       compact_number(run.steady.min_strain));
  return run_limits_problem(run, strain);
}

json run_spec_to_json(const RunSpec& run) {
  json out = json::object();
  for (const RunParameter& rule : run_parameters()) {
    // contact_time appears only when set, so that runs stored before it existed keep their canonical JSON.
    if (rule.kind == ParameterKind::Boolean && !run.scene.measure_contact_time) continue;
    out[std::string(rule.key)] = value_of(run, rule);
  }
  return out;
}

RunSpec run_spec_from_json(const json& in) {
  if (!in.is_object()) throw std::invalid_argument("run spec: expected a JSON object, got " + shown(in));
  RunSpec run;
  std::vector<std::string> problems;
  for (const auto& [key, value] : in.items()) {
    const RunParameter* rule = find_parameter(key);
    if (!rule) {
      problems.push_back(pointer("", key) + ": unknown key");
      continue;
    }
    // Types only: a RunSpec built in code may lie outside the ranges a study file allows.
    RunParameter unbounded = *rule;
    unbounded.lower.reset();
    unbounded.upper.reset();
    if (rule->kind == ParameterKind::Integer) unbounded.lower = Bound{-kIntMax, true}, unbounded.upper = Bound{kIntMax, true};
    Checker checker;
    if (checker.check_value(unbounded, value, pointer("", key))) apply_value(run, *rule, value);
    for (const StudyError& e : checker.errors()) problems.push_back(e.to_string());
  }
  if (!problems.empty()) {
    std::string message = "run spec:";
    for (const std::string& p : problems) message += " " + p + ";";
    message.pop_back();
    throw std::invalid_argument(message);
  }
  return run;
}

}  // namespace shearstudy
