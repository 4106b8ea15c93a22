// How one study-file value is checked against its row of the parameter table, and how it sets or reads the
// RunSpec field the row names. Shared by the study-file parser (study.cpp) and one run's JSON
// (run_spec_json.cpp); not part of the study room's interface (study.h is).
#pragma once

#include <cstddef>
#include <limits>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include <nlohmann/json.hpp>

#include "engine/study/parameters.h"
#include "engine/study/study.h"

namespace shearstudy::study_values {

using json = nlohmann::json;

inline constexpr double kIntMax = static_cast<double>(std::numeric_limits<int>::max());

// A value as an error message shows it: numbers compacted, long values cut to 60 characters.
std::string shown(const json& value);
// JSON Pointer of a child: parent + "/" + key (with ~ and / escaped), or parent + "/" + index.
std::string pointer(const std::string& parent, std::string_view key);
std::string pointer(const std::string& parent, std::size_t index);

double as_double(const json& v);  // -0.0 reads as 0.0

// Value checks against a parameter row. Each appends its errors (with their JSON Pointer) and returns whether
// the value was valid.
class Checker {
 public:
  void error(std::string path, std::string message) { errors_.push_back({std::move(path), std::move(message)}); }
  std::vector<StudyError>& errors() { return errors_; }

  // "in [1, 1000]", "> 0": the bounds in full, not compacted as values are.
  static std::string describe_range(const RunParameter& rule);
  static bool in_range(const RunParameter& rule, double v);
  // What a valid value is, as the error message says it: "a number in (0, 1]".
  static std::string expected(const RunParameter& rule);
  // JSON Schema's "integer": any number with a zero fractional part, so 50.0 and 5e1 are integers too.
  static bool is_integral(const json& v);

  bool check_number(const RunParameter& rule, const json& v, const std::string& path, std::string_view what);
  bool check_value(const RunParameter& rule, const json& v, const std::string& path);

 private:
  std::vector<StudyError> errors_;
};

// Sets the field of a RunSpec that a (validated) study value names.
void apply_value(RunSpec& run, const RunParameter& rule, const json& v);
// The field's value as the study file writes it.
json value_of(const RunSpec& run, const RunParameter& rule);

}  // namespace shearstudy::study_values
