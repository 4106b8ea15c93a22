// The page of a study while it runs; see study_page.h.
#include "engine/web/study_page.h"

#include <cstdio>
#include <utility>

#include <fmt/format.h>

#include "engine/run/session.h"
#include "engine/web/server.h"

namespace shearstudy {

void serve_study_session(StatusServer& server, StudySession& session, std::function<int()> threads,
                         std::atomic<bool>& stop, const std::string& db_path) {
  session.progress().keep_samples();
  LiveSource live = [&session, threads = std::move(threads)] {
    const Progress::Snapshot view = session.progress().snapshot();
    LiveStatus status{view.elapsed_s, view.done, view.left, threads(), {}};
    for (std::size_t i = 0; i < view.runs.size(); ++i)
      if (view.runs[i].running)
        status.running.push_back({session.run_id(i), view.runs[i].strain, view.runs[i].steady,
                                  [&session, i] { return session.progress().samples_of(i); }});
    return status;
  };
  server.start(db_path, std::move(live), [&stop] { stop.store(true); });
  // fputs, not fmt::print, which throws when stderr refuses the write (`run --serve 2>&1 | head -1`).
  std::fputs(fmt::format("shearstudy: the study's page is at {} (its stop button asks for the token {})\n",
                         server.url(), server.token())
                 .c_str(),
             stderr);
  std::fflush(stderr);
}

}  // namespace shearstudy
