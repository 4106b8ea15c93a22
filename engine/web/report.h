// `shearstudy report`: one self-contained HTML file of a study that outlives the run and the server: the web
// page's own files with Debian's Chart.js and the answers of the /api/ endpoints for that study inlined, so
// that it opens from disk with the network off and shows the same views as `serve`.
#pragma once

#include <optional>
#include <string>

namespace shearstudy {

struct ReportOptions {
  std::string db_path;
  std::optional<std::string> study;  // by name; the database's first study if none
  std::string out;                   // a new file: an existing one is refused
};

// Writes the report through a temporary file beside `out`, renamed onto it only if no file of that name exists
// by then. Returns 0, or 2 (nothing written) for a bad --db, --study or --out, or 1 when the writing fails.
int report_command(const ReportOptions& options);

// The HTML text of the report of `study` (a name; the first study if none) of the database: for tests and the
// command. Throws StoreError for an unusable database and std::invalid_argument naming --study.
std::string report_html(const std::string& db_path, const std::optional<std::string>& study);

}  // namespace shearstudy
