// Study files: the JSON a researcher writes, its validation, and its expansion into RunSpecs.
// The format is defined by schemas/study.schema.json; parse_study() is the one place that enforces it and it
// reports every error at once, each with its JSON Pointer path. tests/study_corpus/ holds files that both
// this parser and the schema must accept or reject alike (tests/check_study_schema.py).
#pragma once

#include <cstddef>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "engine/study/parameters.h"
#include "engine/study/run_spec.h"

namespace shearstudy {

inline constexpr int kMaxReplicas = 1000;
// The CLI asks for --yes before running more runs than this.
inline constexpr std::size_t kLargeStudyRuns = 10000;
// parse_study() refuses to expand past this many runs (counted before duplicates are removed): such a study is
// a mistake, and expanding it would exhaust memory before anyone could be asked.
inline constexpr std::size_t kMaxStudyRuns = 1000000;

struct StudyError {
  std::string path;     // JSON Pointer into the study file ("" is the document itself)
  std::string message;  // what was expected, and what was found
  // "path: message", with "(document)" for the empty path.
  std::string to_string() const;
};

struct Study {
  std::string name;
  std::string description;
  // The file as written, normalized: "$schema" dropped, absent top-level keys filled in (description "",
  // base {}, grids [], replicas 1), object keys sorted. Equal specs dump to equal strings.
  nlohmann::json spec;
  // The base point with every default filled in, in study-file keys (box always as [a, b, c]).
  nlohmann::json base;
  // One run per distinct point and replica: points in expansion order (grid order, then lexicographic over
  // the value indices with keys ranked as in study_grid_keys(), the last key varying fastest; a point equal
  // in every RunSpec field to an earlier one is dropped), and for each point its replicas 0..replicas-1.
  std::vector<RunSpec> runs;
  int replicas = 1;
  std::size_t point_count = 0;  // distinct points; runs.size() == point_count * replicas
};

struct StudyParseResult {
  std::optional<Study> study;  // set if and only if errors is empty
  std::vector<StudyError> errors;
};

// Validates a study document and expands it. Every error found is reported, not just the first.
// Replica r of every point gets the packing seed base.seed + r (mod 2^64): the same seed for the same replica
// at every point, so points of a study differ only by their parameters, and replica 0 runs on the base seed.
StudyParseResult parse_study(const nlohmann::json& document);
// Reads and parses a study file. A missing or unreadable file, or invalid JSON (with nlohmann's line and
// column), is reported as one error at path "".
StudyParseResult load_study_file(const std::string& path);

// The keys "base" accepts, and the subset a grid may list, both in the fixed key order of the expansion.
// Not gridded: seed (replicas derive from it), the physical units (results do not depend on them) and
// checkpoint_interval_s (wall-clock bookkeeping that does not change a run's results).
const std::vector<std::string>& study_base_keys();
const std::vector<std::string>& study_grid_keys();

// The packer's N for the scene (sim/packing.h).
double estimated_particle_count(const SceneParams& scene);
// Relative cost of a run in particle-steps: estimated_particle_count * steps_per_unit_strain * max_strain.
// An upper bound (a run may converge before max_strain; packing and sampling are not counted), used to order
// runs most-expensive-first and for `validate`'s estimate of a study's size.
double estimated_cost(const RunSpec& run);

// One line naming a run: "C=0.6 K*=1e4 e=0.7 mu=0.5 n_dt=50 box=10 seed=1", followed by any other setting
// that differs from the RunSpec default (by its study key, e.g. "max_strain=50"), and "replica=r" if r > 0.
std::string describe_run(const RunSpec& run);

// Sets one parameter of a run from a value written as in a study file, checked by the same rules (kind and
// bounds). Returns the error, "expected ..., got ...", or nothing when the value was taken.
std::optional<std::string> set_parameter_from_json(RunSpec& run, const RunParameter& parameter,
                                                   const nlohmann::json& value);
// The rules across parameters for one run, as parse_study applies them to every point: max_strain >= min_strain
// and run_limits_problem(). `strain` is a fixed strain to run to instead of the stopping rule.
std::optional<std::string> run_spec_problem(const RunSpec& run, std::optional<double> strain = std::nullopt);

// A run as JSON in study-file keys plus "replica"; without "replica" it is a valid "base" of a study file
// that reproduces the run (as replica 0). run_spec_from_json(run_spec_to_json(r)) equals r in every field.
nlohmann::json run_spec_to_json(const RunSpec& run);
// Missing keys take the RunSpec defaults. Unknown keys and values of the wrong type throw
// std::invalid_argument; ranges are not checked here (that is parse_study's job), so any RunSpec round-trips.
RunSpec run_spec_from_json(const nlohmann::json& json);

}  // namespace shearstudy
