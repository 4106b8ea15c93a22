// The self-contained study report; see report.h.
#include "engine/web/report.h"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <stdexcept>
#include <string_view>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "engine/run/run_options.h"
#include "engine/store/store.h"
#include "engine/web/api.h"

#ifndef SHEARSTUDY_CHARTJS
#error "SHEARSTUDY_CHARTJS must name Debian's chart.min.js (CMake finds it)"
#endif

namespace shearstudy {

namespace {

using json = nlohmann::json;

struct Asset {
  std::string_view path;
  std::string_view content_type;
  std::string_view text;
};

// engine/web/assets/*, compiled in by CMake (generated/web_assets.inc defines kAssets), as server.cpp serves them.
#include "web_assets.inc"

// A run's series in the report: at most this many samples (every k-th), so that a study of a few hundred runs
// stays a file of a few megabytes.
constexpr std::size_t kReportSamples = 400;

std::string_view asset(std::string_view name) {
  for (const Asset& a : kAssets)
    if (a.path == name) return a.text;
  throw std::logic_error(fmt::format("the page's {} is not compiled in", name));
}

std::string read_chart_js() {
  std::ifstream file(SHEARSTUDY_CHARTJS, std::ios::binary);
  std::ostringstream text;
  text << file.rdbuf();
  if (text.str().empty())
    throw std::runtime_error(fmt::format("{} is missing or empty (Debian's libjs-chart.js)", SHEARSTUDY_CHARTJS));
  return text.str();
}

// Text placed inside <script>: nothing in it may close the element.
std::string script_text(std::string_view text, std::string_view what) {
  std::string lower(text);
  for (char& c : lower) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  if (lower.find("</script") != std::string::npos || lower.find("<!--") != std::string::npos)
    throw std::logic_error(fmt::format("{} holds text that would end its <script> element", what));
  return std::string(text);
}

void replace_once(std::string& page, std::string_view from, const std::string& to) {
  const auto at = page.find(from);
  if (at == std::string::npos) throw std::logic_error(fmt::format("the page has no '{}' to inline", from));
  page.replace(at, from.size(), to);
}

// The answers as a JavaScript value: every '<' escaped, so that no string can end the script.
std::string inline_json(const json& value) {
  std::string text = value.dump();
  std::string out;
  out.reserve(text.size());
  for (char c : text) {
    if (c == '<') out += "\\u003c";
    else out += c;
  }
  return out;
}

std::string utc_now() {
  const std::time_t now = std::chrono::system_clock::to_time_t(std::chrono::system_clock::now());
  std::tm utc{};
  gmtime_r(&now, &utc);
  char text[32];
  std::strftime(text, sizeof text, "%Y-%m-%dT%H:%M:%SZ", &utc);
  return text;
}

// Every `every`-th sample of a run's series (and the last), with the stride recorded.
void thin_series(json& document) {
  json& series = document["series"];
  const std::size_t n = series["strain"].size();
  const std::size_t every = n > kReportSamples ? (n + kReportSamples - 1) / kReportSamples : 1;
  series["every"] = every;
  if (every == 1) return;
  auto thin = [&](json& values) {
    json kept = json::array();
    for (std::size_t i = 0; i < values.size(); i += every) kept.push_back(values[i]);
    if ((values.size() - 1) % every != 0) kept.push_back(values.back());
    values = std::move(kept);
  };
  thin(series["strain"]);
  for (auto& [name, values] : series["values"].items()) thin(values);
}

}  // namespace

std::string report_html(const std::string& db_path, const std::optional<std::string>& study_name) {
  StatusApi api(db_path);
  json answers = json::object();
  // Each answer under the path the page asks for (engine/web/assets/app.js builds the same strings).
  auto ask = [&](const std::string& endpoint, const ApiQuery& query, const std::string& path) {
    const ApiResponse response = api.answer(endpoint, query);
    json body = json::parse(response.body);
    if (response.status == 503) throw StoreError(body.value("error", "the database cannot be read"));
    answers[path] = {{"status", response.status}, {"body", body}};
    return body;
  };
  const json all = json::parse(api.answer("study", {}).body);
  if (!all.contains("studies")) throw StoreError(all.value("error", "the database cannot be read"));
  const json* chosen = nullptr;
  std::string names;
  for (const json& s : all["studies"]) {
    names += fmt::format("{}{}", names.empty() ? "" : ", ", s["name"].get<std::string>());
    if (!chosen && (!study_name || s["name"] == *study_name)) chosen = &s;
  }
  if (!chosen)
    throw std::invalid_argument(study_name ? fmt::format("--study: no study named '{}' in {} (studies: {})", *study_name,
                                                         db_path, names.empty() ? "none" : names)
                                           : fmt::format("--db: {} holds no study", db_path));
  const std::string id = std::to_string((*chosen)["id"].get<std::int64_t>());
  ask("quantities", {}, "/api/quantities");
  ask("study", {{"study", id}}, "/api/study?study=" + id);
  ask("provenance", {{"study", id}}, "/api/provenance?study=" + id);
  ask("sensitivity", {{"study", id}}, "/api/sensitivity?study=" + id);
  for (const std::string quantity : {"P", "sigma_yy", "sigma_xy", "coordination"})
    ask("transition", {{"quantity", quantity}, {"study", id}}, fmt::format("/api/transition?study={}&quantity={}", id, quantity));
  ask("runs", {{"quantities", "all"}, {"study", id}}, fmt::format("/api/runs?study={}&quantities=all", id));
  const json runs = ask("runs", {{"study", id}}, "/api/runs?study=" + id);
  for (const json& run : runs["runs"]) {
    const std::string run_id = std::to_string(run["id"].get<std::int64_t>());
    ask("run", {{"id", run_id}}, "/api/run?id=" + run_id);
    json& stored = answers["/api/run?id=" + run_id];
    if (stored["status"] == 200) thin_series(stored["body"]);
  }
  const json report{{"study_id", (*chosen)["id"]}, {"study", (*chosen)["name"]}, {"written", utc_now()},
                    {"answers", answers}};

  std::string page(asset("index.html"));
  replace_once(page, "<title>shearstudy</title>",
               fmt::format("<title>shearstudy report: {}</title>", (*chosen)["name"].get<std::string>()));
  replace_once(page, R"(<link rel="stylesheet" href="/style.css">)",
               fmt::format("<style>\n{}</style>", script_text(asset("style.css"), "style.css")));
  replace_once(page, R"(<script src="/chart.js"></script>)",
               fmt::format("<script>\n{}\n</script>", script_text(read_chart_js(), SHEARSTUDY_CHARTJS)));
  replace_once(page, R"(<script src="/app.js" defer></script>)",
               fmt::format("<script>\nwindow.SHEARSTUDY_REPORT = {};\n</script>\n<script>\n{}</script>",
                           inline_json(report), script_text(asset("app.js"), "app.js")));
  return page;
}

int report_command(const ReportOptions& options) {
  namespace fs = std::filesystem;
  const auto refused = [](const std::string& message) {
    fmt::print(stderr, "shearstudy report: {}\n", message);
    return exit_status::usage;
  };
  if (options.out.empty()) return refused("--out: expected the name of a new file");
  struct stat existing {};
  if (::lstat(options.out.c_str(), &existing) == 0)
    return refused(fmt::format("--out: {} exists; the report writes only a new file (remove it or name another)",
                               options.out));
  const fs::path out(options.out);
  const fs::path directory = out.has_parent_path() ? out.parent_path() : fs::path(".");
  std::string html;
  try {
    html = report_html(options.db_path, options.study);
  } catch (const StoreError& e) {
    return refused(e.what());
  } catch (const std::invalid_argument& e) {
    return refused(e.what());
  } catch (const std::exception& e) {
    fmt::print(stderr, "shearstudy report: {}\n", e.what());
    return exit_status::failures;
  }
  // A temporary file of our own beside the target, then a rename that refuses to replace anything.
  std::string temporary = (directory / fmt::format(".{}.XXXXXX", out.filename().string())).string();
  const int fd = ::mkstemp(temporary.data());
  if (fd < 0)
    return refused(fmt::format("--out: cannot write in {}: {}", directory.string(), std::strerror(errno)));
  const mode_t mask = ::umask(0);
  ::umask(mask);
  ::fchmod(fd, 0666 & ~mask);
  std::size_t written = 0;
  while (written < html.size()) {
    const ssize_t n = ::write(fd, html.data() + written, html.size() - written);
    if (n <= 0) break;
    written += static_cast<std::size_t>(n);
  }
  const bool complete = written == html.size() && ::fsync(fd) == 0;
  const int write_errno = errno;
  ::close(fd);
  if (!complete) {
    ::unlink(temporary.c_str());
    fmt::print(stderr, "shearstudy report: cannot write {}: {}\n", temporary, std::strerror(write_errno));
    return exit_status::failures;
  }
  if (::renameat2(AT_FDCWD, temporary.c_str(), AT_FDCWD, options.out.c_str(), RENAME_NOREPLACE) != 0) {
    const int rename_errno = errno;
    bool linked = false;
    // A file system without renameat2's flag: a hard link also refuses an existing name.
    if (rename_errno == EINVAL || rename_errno == ENOSYS) linked = ::link(temporary.c_str(), options.out.c_str()) == 0;
    const int link_errno = errno;
    ::unlink(temporary.c_str());
    if (!linked) {
      const int why = rename_errno == EINVAL || rename_errno == ENOSYS ? link_errno : rename_errno;
      if (why == EEXIST)
        return refused(fmt::format("--out: {} appeared while the report was written; it was left as it is",
                                   options.out));
      fmt::print(stderr, "shearstudy report: cannot create {}: {}\n", options.out, std::strerror(why));
      return exit_status::failures;
    }
  }
  fmt::print("shearstudy report: wrote {} ({} bytes)\n", options.out, html.size());
  return exit_status::ok;
}

}  // namespace shearstudy
