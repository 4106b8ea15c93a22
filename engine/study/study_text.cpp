// The text of the study commands; see study_text.h.
#include "engine/study/study_text.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <ctime>

#include <fmt/chrono.h>
#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "engine/study/parameters.h"
#include "engine/study/value_rules.h"

namespace shearstudy {

namespace {

using json = nlohmann::json;

std::string json_value_text(const json& v) {
  if (v.is_number()) return short_number(v.get<double>());
  if (v.is_array() && v.size() == 3 && v[0] == v[1] && v[1] == v[2]) return json_value_text(v[0]);
  if (v.is_array()) {
    std::string text;
    for (const json& item : v) {
      if (!text.empty()) text += 'x';
      text += json_value_text(item);
    }
    return text;
  }
  return v.dump();
}

}  // namespace

std::string printable(std::string_view text) {
  std::string shown;
  for (const char c : text) {
    const auto byte = static_cast<unsigned char>(c);
    shown += byte < 0x20 || byte == 0x7f ? fmt::format("\\x{:02x}", byte) : std::string(1, c);
  }
  return shown;
}

std::string shell_word(std::string_view text) {
  const bool plain = !text.empty() && std::all_of(text.begin(), text.end(), [](char c) {
    return (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') ||
           std::string_view("_./+-:=@%,").find(c) != std::string_view::npos;
  });
  if (plain) return std::string(text);
  std::string word = "'";
  for (char c : text) word += c == '\'' ? std::string("'\\''") : std::string(1, c);
  return word + "'";
}

// Three significant digits, exponents without "+" and leading zeros: 10000 -> "1e4", 0.55 -> "0.55".
std::string short_number(double v) {
  std::string text = fmt::format("{:.3g}", v);
  const auto e = text.find('e');
  if (e == std::string::npos) return text;
  std::string exponent = text.substr(e + 1);
  const bool negative = exponent.front() == '-';
  exponent.erase(0, exponent.find_first_not_of("+-0"));
  return text.substr(0, e) + "e" + (negative ? "-" : "") + (exponent.empty() ? "0" : exponent);
}

std::string table_number(double v, int digits) {
  if (std::isnan(v)) return "-";
  return fmt::format("{:.{}g}", v, digits);
}

std::string duration_text(double seconds) {
  if (!std::isfinite(seconds) || seconds < 0) return "?";
  if (seconds < 86400 * 2) {
    const auto s = static_cast<long long>(std::llround(seconds));
    if (s < 60) return fmt::format("{}s", s);
    if (s < 3600) return fmt::format("{}m{:02}s", s / 60, s % 60);
    return fmt::format("{}h{:02}m", s / 3600, (s % 3600) / 60);
  }
  const double days = seconds / 86400.0;
  if (days < 730) return fmt::format("{:.1f} days", days);
  return short_number(days / 365.25) + " years";
}

std::string timestamp() {
  return fmt::format("{:%Y-%m-%d %H:%M:%S}", fmt::localtime(std::time(nullptr)));
}

// A short name for each run of a study: the settings that vary among its runs ("C=0.6 kstar=1e4"), or the
// full describe_run() line when nothing varies.
std::vector<std::string> run_labels(const Study& study) {
  // Every gridded key's value, also where the run's JSON leaves it out at its default.
  std::vector<json> specs;
  specs.reserve(study.runs.size());
  for (const RunSpec& run : study.runs) {
    json& spec = specs.emplace_back(json::object());
    for (const std::string& key : study_grid_keys()) spec[key] = study_values::value_of(run, run_parameter(key));
  }
  std::vector<std::string> varying;
  for (const std::string& key : study_grid_keys())
    for (const json& spec : specs)
      if (spec.at(key) != specs.front().at(key)) {
        varying.push_back(key);
        break;
      }
  std::vector<std::string> labels;
  labels.reserve(study.runs.size());
  for (std::size_t i = 0; i < study.runs.size(); ++i) {
    if (varying.empty()) {
      labels.push_back(describe_run(study.runs[i]));
      continue;
    }
    std::string label;
    for (const std::string& key : varying)
      label += fmt::format("{}{}={}", label.empty() ? "" : " ", key, json_value_text(specs[i].at(key)));
    if (study.replicas > 1) label += fmt::format(" replica={}", study.runs[i].replica);
    labels.push_back(std::move(label));
  }
  return labels;
}

std::string result_text(const FinishedRun& run) {
  auto quantity = [&](Quantity q) {
    const QuantityResult& r = run.quantities[static_cast<std::size_t>(q)];
    return fmt::format("{} {} +- {}", quantity_name(q), short_number(r.mean), short_number(r.standard_error));
  };
  return fmt::format("strain {:.1f}, steady from {:.1f}; {}, {}, {}, (W - Gamma)/W {} +- {}", run.total_strain,
                     run.steady_state_start_strain, quantity(Quantity::sigma_yy), quantity(Quantity::mu_eff),
                     quantity(Quantity::P), short_number(run.energy_balance), short_number(run.energy_balance_err));
}

void print_study_errors(const std::string& path, const std::vector<StudyError>& errors) {
  for (const StudyError& error : errors) fmt::print(stderr, "{}: {}\n", path, error.to_string());
}

void RunTally::add(std::string_view status) {
  if (status == run_status::pending) ++pending;
  else if (status == run_status::interrupted) ++interrupted;
  else if (status == run_status::done) ++done;
  else if (status == run_status::not_converged) ++not_converged;
  else if (status == run_status::failed) ++failed;
  else ++other;
}

std::string RunTally::text() const {
  std::string line = fmt::format("{} done, {} not_converged, {} failed", done, not_converged, failed);
  if (interrupted) line += fmt::format(", {} interrupted", interrupted);
  if (pending) line += fmt::format(", {} pending", pending);
  if (other) line += fmt::format(", {} running", other);
  return line;
}

}  // namespace shearstudy
