// The page of `run --serve` (run_page.h): binding, serving the session through engine/web/study_page.h, stopping.
#include "engine/cli/run_page.h"

#include <fmt/format.h>

#include "engine/run/exit_status.h"
#include "engine/run/mpi_transport.h"
#include "engine/store/store.h"
#include "engine/web/study_page.h"

namespace shearstudy {

std::optional<int> RunPage::bind() {
  if (!options_.serve_port) return std::nullopt;
  try {
    server_.emplace(options_.serve_bind, *options_.serve_port);
  } catch (const WebError& error) {
    fmt::print(stderr, "shearstudy: --serve: {}\n", error.what());
    return exit_status::usage;
  }
  return std::nullopt;
}

std::optional<int> RunPage::start(StudySession& session, std::function<int()> threads, std::atomic<bool>& stop) {
  if (!server_) return std::nullopt;
  try {
    serve_study_session(*server_, session, std::move(threads), stop, options_.db_path);
  } catch (const StoreError& error) {
    fmt::print(stderr, "shearstudy: --serve: {}\n", error.what());
    return exit_status::failures;
  }
  return std::nullopt;
}

CoordinatorPage RunPage::hooks() {
  return {.bind = [this] { return bind(); },
          .start = [this](StudySession& session, std::function<int()> threads,
                          std::atomic<bool>& stop) { return start(session, std::move(threads), stop); },
          .stop = [this] { stop(); }};
}

}  // namespace shearstudy
