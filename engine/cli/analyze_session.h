// What every `analyze` command shares: the results store opened read-only with the studies asked for, the analyses
// row recorded (a warning once when the store cannot take it), and the pieces of the printed tables. Defined in
// analyze_commands.cpp; the commands are analyze_transition.cpp, analyze_sensitivity.cpp, analyze_balance.cpp,
// analyze_rheology.cpp and analyze_accuracy.cpp.
#pragma once

#include <cstdint>
#include <iosfwd>
#include <memory>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include <nlohmann/json_fwd.hpp>

#include "engine/analysis/analysis.h"
#include "engine/cli/analyze_commands.h"
#include "engine/run/exit_status.h"
#include "engine/store/store.h"

namespace shearstudy::analyze_support {

inline constexpr double kNaN = kAnalysisNaN;

// An open store and the studies to analyse, or the exit status of a failure already reported.
struct Session {
  std::unique_ptr<ResultsStore> store;
  std::vector<StudyRow> studies;
  int status = exit_status::ok;
  std::string command;
  bool warned = false;  // that the analyses are not recorded
};

// The store is opened read-only: analysing never creates, migrates or converts a file; the analyses row is
// written through ResultsStore::record_analysis().
Session open_session(const AnalyzeOptions& options, std::string_view command, std::ostream& err);

// Records one analysis; a store that cannot take it (read-only, busy) gets a warning once, and the analysis
// printed stands.
void record(Session& s, std::ostream& err, std::string_view kind, std::int64_t study_id,
            std::optional<std::string_view> quantity, double C_t, double C_t_err, const nlohmann::json& result);

// "1.23+-0.045": a value and its error as the tables print them.
std::string with_err(ValueError v);
// "0.4, 0.5, 0.6".
std::string list(std::span<const double> v);
// The points of one study.
std::vector<GridPoint> points_of(std::span<const GridPoint> all, std::int64_t study_id);

}  // namespace shearstudy::analyze_support
