// The files of `shearstudy snapshot` (snapshot.h): the mark by which it knows a file as its own, a new file beside an
// output renamed over it in one step only if the output may be replaced, and the plotting script run without a
// shell. Internal to snapshot.cpp and vtk_writer.cpp.
#pragma once

#include <optional>
#include <string>
#include <string_view>
#include <vector>

namespace shearstudy::snapshot_files {

// The mark of a file snapshot wrote: the start of each .vtp file (its second line), and the Software text of
// the force-network PNG (tools/force_network.py writes it). An existing output is replaced only when it has it.
inline constexpr std::string_view kVtpStart = "<?xml version=\"1.0\"?>\n<!-- written by shearstudy snapshot -->\n";
inline constexpr std::string_view kPngSoftware = "shearstudy snapshot (tools/force_network.py)";

// A new empty file beside `path` (in its directory, so that rename() replaces `path` in one step), made with
// O_EXCL so that no name that exists is opened; its name ends in `suffix`. The directory is made if missing.
std::string temporary_beside(const std::string& path, const std::string& suffix, int& fd);
// Renames the finished `temporary` to `path` if snapshot may replace what is there now, else removes it and
// throws the reason.
void replace_with(const std::string& temporary, const std::string& path);
// `out` into a new file beside `path`, then renamed over it (replace_with). Throws std::runtime_error.
void write_output_file(const std::string& path, std::string_view out);
// Runs argv without a shell and waits; -1 when it could not be started or did not exit normally.
int run_process(const std::vector<std::string>& argv, bool quiet);
// find_matplotlib_python(), looked up once.
const std::optional<std::string>& cached_matplotlib_python();

}  // namespace shearstudy::snapshot_files
