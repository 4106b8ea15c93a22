// `run --serve`: the web page of a running study session, for both transports (the one-process flow graph of
// commands.cpp and rank 0 of an MPI job, which takes it as CoordinatorPage hooks). The address is bound before
// anything is written, so that a port in use refuses the run; the page starts after the session's prepare() and
// stops before the session summarizes.
#pragma once

#include <atomic>
#include <functional>
#include <optional>

#include "engine/run/run_options.h"
#include "engine/web/server.h"

namespace shearstudy {

class StudySession;
struct CoordinatorPage;

class RunPage {
 public:
  explicit RunPage(const RunCommandOptions& options) : options_(options) {}

  // Binds serve_bind:serve_port when the options ask for a page: exit_status::usage (with a line on stderr) when
  // it cannot be bound, none otherwise.
  std::optional<int> bind();
  // Serves `session` on the bound address (nothing without --serve); `threads` says how many simulation threads
  // work for it. exit_status::failures (with a line on stderr) when the database cannot be opened for the page.
  std::optional<int> start(StudySession& session, std::function<int()> threads, std::atomic<bool>& stop);
  void stop() { server_.reset(); }
  // The same three as hooks, for the MPI transport (engine/run/mpi_transport.h).
  CoordinatorPage hooks();

 private:
  const RunCommandOptions& options_;
  std::optional<StatusServer> server_;
};

}  // namespace shearstudy
