// The checks of one study-file value against its parameter row, and the RunSpec field it sets (value_rules.h).
#include "engine/study/value_rules.h"

#include <cmath>
#include <cstdint>
#include <type_traits>
#include <variant>

#include <fmt/format.h>

#include "engine/study/study_text.h"

namespace shearstudy::study_values {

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

std::string Checker::describe_range(const RunParameter& rule) {
  // kPositiveNormal reads as "> 0": its subnormal gap gets a hint of its own.
  auto lo = rule.lower;
  if (lo && lo->value == kPositiveNormal.value) lo = Bound{0, false};
  const auto& hi = rule.upper;
  if (lo && hi)
    return fmt::format("in {}{}, {}{}", lo->inclusive ? "[" : "(", lo->value, hi->value, hi->inclusive ? "]" : ")");
  if (lo) return fmt::format("{} {}", lo->inclusive ? ">=" : ">", lo->value);
  if (hi) return fmt::format("{} {}", hi->inclusive ? "<=" : "<", hi->value);
  return "";
}

bool Checker::in_range(const RunParameter& rule, double v) {
  if (rule.lower && (rule.lower->inclusive ? v < rule.lower->value : v <= rule.lower->value)) return false;
  if (rule.upper && (rule.upper->inclusive ? v > rule.upper->value : v >= rule.upper->value)) return false;
  return true;
}

std::string Checker::expected(const RunParameter& rule) {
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

bool Checker::is_integral(const json& v) {
  if (v.is_number_integer()) return true;
  if (!v.is_number_float()) return false;
  const double d = v.get<double>();
  return std::isfinite(d) && d == std::floor(d);
}

bool Checker::check_number(const RunParameter& rule, const json& v, const std::string& path, std::string_view what) {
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

bool Checker::check_value(const RunParameter& rule, const json& v, const std::string& path) {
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

double as_double(const json& v) { return v.get<double>() + 0.0; }  // + 0.0 turns -0.0 into 0.0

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

}  // namespace shearstudy::study_values
