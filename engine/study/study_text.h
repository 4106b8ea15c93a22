// The text the study commands print (engine/run/), so that every command says the same thing the same way:
// numbers, durations, run labels, run counts by status, a finished run's one-line result, a study's errors.
#pragma once

#include <cstddef>
#include <string>
#include <string_view>
#include <vector>

#include "engine/study/run_record.h"
#include "engine/study/study.h"

namespace shearstudy {

// Three significant digits, exponents without "+" and leading zeros: 10000 -> "1e4", 0.55 -> "0.55".
std::string short_number(double v);
// A number in a printed table: `digits` significant digits, "-" for NaN so that missing values stand out.
std::string table_number(double v, int digits = 4);
// "42s", "3m07s", "5h02m", "2.5 days", "3.1e8 years"; "?" for a negative or non-finite time.
std::string duration_text(double seconds);
// Local wall-clock time, "2026-12-13 17:30:00".
std::string timestamp();
// A short name for each run of a study: the settings that vary among its runs ("C=0.6 kstar=1e4"), or the
// full describe_run() line when nothing varies.
std::vector<std::string> run_labels(const Study& study);
// "strain 20.0, steady from 0.3; sigma_yy 151 +- 1.7, mu_eff 0.393 +- 0.004, P 5.85 +- 0.1, (W - Gamma)/W ...".
std::string result_text(const FinishedRun& run);
// `text` with each control byte (below 0x20, and 0x7f) written as \xNN: a user's word echoed in a message stays on
// its line and cannot move the cursor or retitle the terminal.
std::string printable(std::string_view text);
// `text` as one word a POSIX shell reads back unchanged: as it is when every byte is a letter, a digit or one of
// _ . / + - : = @ % , (and it is not empty), else in single quotes, each ' written '\''. For the commands the
// study commands print for a user to paste ("sqlite3 'my results.sqlite' ...").
std::string shell_word(std::string_view text);
// Every error of a study file, one line each on stderr: "PATH: /base/e: ...".
void print_study_errors(const std::string& path, const std::vector<StudyError>& errors);

// Runs counted by status, and the summary line "19 done, 2 not_converged, 0 failed[, ...]".
struct RunTally {
  std::size_t pending = 0, interrupted = 0, done = 0, not_converged = 0, failed = 0, other = 0;
  void add(std::string_view status);
  std::string text() const;
};

}  // namespace shearstudy
