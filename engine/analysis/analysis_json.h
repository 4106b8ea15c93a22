// The analyses as JSON: the documents `shearstudy analyze transition|sensitivity|balance|rheology|accuracy --json`
// print, the rows they record in the analyses table, and the families the web page's /api/transition and
// /api/sensitivity serve. One writer for each, so that the command line, the database and the page agree.
// NaN is written as null.
#pragma once

#include <span>
#include <string_view>
#include <vector>

#include <nlohmann/json_fwd.hpp>

#include "engine/analysis/accuracy.h"
#include "engine/analysis/analysis.h"
#include "engine/analysis/rheology.h"
#include "engine/store/rows.h"

namespace shearstudy {

// A family's fixed parameters: every point parameter but C and kstar, one value each (three for box), n_dt as an
// integer.
nlohmann::json fixed_parameters_json(const RunSpec& fixed);

// transition: the document, one study's section and its analyses row; one family (also /api/transition's).
nlohmann::json transition_document_json(std::string_view quantity, const CrossingOptions& options);
nlohmann::json transition_family_json(const TransitionFamily& family);
nlohmann::json transition_study_json(const StudyRow& study, std::span<const TransitionFamily> families);
nlohmann::json transition_record_json(const nlohmann::json& section, std::string_view quantity);

// sensitivity: one study's analysis of its `points` around `reference` (also /api/sensitivity's).
nlohmann::json sensitivity_document_json();
nlohmann::json sensitivity_study_json(const StudyRow& study, const RunSpec& reference,
                                      const SensitivityAnalysis& analysis, std::span<const GridPoint> points);
nlohmann::json sensitivity_record_json(const nlohmann::json& section);

// balance: one run's check, one study's runs.
nlohmann::json balance_document_json();
nlohmann::json balance_run_json(const RunEnergyBalance& run, const BalanceCheck& check);
nlohmann::json balance_study_json(const StudyRow& study, std::size_t checked, std::size_t not_closed,
                                  const nlohmann::json& runs);
nlohmann::json balance_record_json(const nlohmann::json& section);

// rheology: the fits and points of one family.
nlohmann::json rheology_document_json();
nlohmann::json rheology_family_json(const RheologyFamily& family);
nlohmann::json rheology_study_json(const StudyRow& study, std::span<const RheologyFamily> families);
nlohmann::json rheology_record_json(const nlohmann::json& section);

// accuracy: per study its families (state, most accurate point, series per setting) and the recommendations.
nlohmann::json accuracy_document_json(std::span<const double> tolerances);
nlohmann::json accuracy_study_json(const StudyRow& study, std::span<const AccuracyFamily> families,
                                   std::span<const SettingRecommendation> recommendations,
                                   std::span<const AccuracyPoint> points);
nlohmann::json accuracy_record_json(const nlohmann::json& section);

}  // namespace shearstudy
