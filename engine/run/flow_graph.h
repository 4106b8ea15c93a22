// The one-process executor of a study session: one oneTBB flow graph, as in oneTBB's fgbzip2 example. An
// input_node hands out the session's jobs, most expensive first; a function_node with concurrency = threads
// runs each simulation serially on one thread; one serial function_node, the writer, applies every run event
// to the session (runs started, checkpoints, finished and failed runs) in arrival order.
#pragma once

#include <atomic>

#include "engine/run/execute.h"
#include "engine/run/session.h"

namespace shearstudy {

// Runs every job of a prepared session, `threads` at once, until none is left or `stop` is set.
void run_in_flow_graph(StudySession& session, int threads, const SimulateRun& simulate, std::atomic<bool>& stop);

}  // namespace shearstudy
