// The run parameters: one row each in run_parameters(), the single list of every parameter's key, kind,
// field, bounds (with the reason a user reads when a value breaks them), units and meaning. Study-file
// validation, RunSpec <-> JSON, equality and hashing, the runs columns the store binds, the analysis' point
// columns and the `simulate` flags all follow from it. How to add a parameter: ARCHITECTURE.md.
#pragma once

#include <array>
#include <cstdint>
#include <limits>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <variant>
#include <vector>

#include "engine/study/run_spec.h"

namespace shearstudy {

enum class ParameterKind {
  Number,   // a double
  Integer,  // an int (JSON Schema's "integer": 50.0 counts)
  Seed,     // a std::uint64_t
  Box,      // three doubles: a number (a cube) or [a, b, c]
  Boolean,
};

// What a parameter is to a study and to the results database.
enum class ParameterRole {
  Point,        // identifies a grid point: a runs column and a column of the summary_replicas key
  Replica,      // seed and replica: tell the replicas of one point apart (runs and summary columns)
  Bookkeeping,  // checkpoint_interval_s: a runs column, but it cannot change results
  SpecOnly,     // contact_time: only in the run's JSON (it adds a measured quantity, not a column)
};

struct Bound {
  double value;
  bool inclusive;
};
// The lower bound of every parameter that must be positive: the smallest normal double, since a subnormal one
// has lost precision and its inverse overflows. Messages describe it as "> 0".
inline constexpr Bound kPositiveNormal{std::numeric_limits<double>::min(), true};

// The densest volume fraction the packer reaches (physics.md: C = 0.65 is already past jamming and starts with
// small load-carrying overlaps). Studies may not ask for more.
inline constexpr double kMaxVolumeFraction = 0.65;
// Smallest box side in mean diameters: below three diameters a particle meets its own periodic images.
inline constexpr double kMinBoxSide = 3.0;
inline constexpr double kMaxBoxSide = 200.0;  // ~1e7 particles, a few GB: what one machine serves
// Polydispersity w must stay below this: the smallest pair's contact lasts (1 - w/2)^1.5 of the mean pair's,
// and n_dt is counted for the mean pair, so wide distributions would be integrated with too few steps.
inline constexpr double kMaxPolydispersity = 0.5;

// The field of a RunSpec a parameter sets, typed by its kind.
using ParameterField = std::variant<double*, int*, std::uint64_t*, std::array<double, 3>*, bool*>;

struct RunParameter {
  std::string_view key;  // the one name: study file, JSON, CLI flag (--key), SQL column
  ParameterKind kind = ParameterKind::Number;
  ParameterRole role = ParameterRole::Point;
  ParameterField (*field)(RunSpec&) = nullptr;
  std::optional<Bound> lower{};
  std::optional<Bound> upper{};
  std::string_view low_hint{};   // why the lower bound, appended to errors below it
  std::string_view high_hint{};  // why the upper bound, appended to errors above it
  bool in_study_file = true;     // replica is derived from "replicas", not written
  bool gridded = true;
  std::string_view not_gridded_reason{};  // when !gridded
  std::string_view units = {};            // "1" for dimensionless in the paper's units (D = rho = gammadot = 1)
  std::string_view meaning = {};          // one line
  // Where the SQL column's name must differ from the key: `e` would be the quantity column E of the summary
  // views (SQL names are case-insensitive), so the restitution's column is `restitution`.
  std::string_view column_override{};
  std::array<std::string_view, 3> aliases{};  // other names a study file may use for the key
  // False for a parameter added after runs were stored: at its default it is left out of the run's JSON (and a
  // study's base), so that those runs and studies keep their canonical JSON and identity.
  bool in_spec_at_default = true;

  bool in_scene() const;  // a field of SceneParams, which the kernel sees (and a checkpoint keeps)
  std::string_view column() const { return column_override.empty() ? key : column_override; }
  bool has_column() const { return role != ParameterRole::SpecOnly; }
  bool is_point() const { return role == ParameterRole::Point; }
};

// Lower-case names of kinds and roles, as the parameters table of the database and `parameters --json` give them
// ("spec" for SpecOnly).
std::string_view kind_name(ParameterKind kind);
std::string_view role_name(ParameterRole role);

// Every run parameter, in the fixed order that ranks keys in a grid's expansion (the last key varies
// fastest) and orders the runs columns.
std::span<const RunParameter> run_parameters();
// The row of a key (not an alias); nullptr if there is none.
const RunParameter* find_parameter(std::string_view key);
// The row of a key, or throws std::logic_error: for code that names a parameter it knows exists.
const RunParameter& run_parameter(std::string_view key);

// The SQL columns of a parameter: the column, or <column>_a, _b, _c for a box.
std::vector<std::string> parameter_columns(const RunParameter& p);
// Every runs column the table defines, in order (the store binds them; a test checks results.sql).
std::vector<std::string> run_columns();

// One point column of the runs table and the summary views (a box has three), in the table's order: the
// columns that make a grid point, as the store reads them and the analyses key their points.
struct PointColumn {
  std::string name;
  const RunParameter* parameter;
  std::size_t side;  // 0 unless the parameter is a box
  double value(const RunSpec& run) const;
};
const std::vector<PointColumn>& point_columns();

// Reading and writing a RunSpec field as a double: Integer and Seed exactly (a seed >= 2^63 is stored in SQL
// as the int64 with the same bits), a box as its three sides (component 0..2), a Boolean as 0 or 1.
double parameter_value(const RunSpec& run, const RunParameter& p, std::size_t component = 0);
void set_parameter_value(RunSpec& run, const RunParameter& p, double value, std::size_t component = 0);
// An Integer, Seed or Boolean parameter exactly, as SQL stores it (a seed >= 2^63 as its negative bit twin).
std::int64_t parameter_integer(const RunSpec& run, const RunParameter& p);
// Equal in every field (the equality under which a study's duplicate points are dropped).
bool same_run_spec(const RunSpec& a, const RunSpec& b);
// Equal in every point parameter, the listed keys left out.
bool same_point(const RunSpec& a, const RunSpec& b, std::span<const std::string_view> except = {});
std::size_t run_spec_hash(const RunSpec& run);

// Limits on what the parameters imply together; validate_run_limits() checks them for one run.
inline constexpr double kMaxRunSteps = 9007199254740992.0;  // 2^53: step counts stay exact in a double
inline constexpr double kMaxRunSamples = 1.0e7;             // every sample (296 bytes) is kept until the run ends
// Time steps per unit strain, 1 / (dt gammadot) with the kernel's own dt (sim/simulation.h, SceneConstants):
// about 3,100 at K* = 1e4, e = 0.7, n_dt = 50.
double steps_per_unit_strain(const SceneParams& scene);
// Why a run cannot be run as specified, run to `strain` (max_strain if not given): its C gives fewer than 2
// particles in its box (the message names the smallest C that gives 2), its time step is not a normal number,
// it would take fewer than one or more than kMaxRunSteps steps, or keep more than kMaxRunSamples samples.
// Empty if it can.
std::optional<std::string> run_limits_problem(const RunSpec& run, std::optional<double> strain = std::nullopt);

// Numbers in messages and run labels: the shorter of the shortest round-trip fixed and scientific forms, so
// that 10000 reads "1e4" and 31.62 reads "31.62". Every double, subnormal and non-finite ones included.
std::string compact_number(double value);

}  // namespace shearstudy
