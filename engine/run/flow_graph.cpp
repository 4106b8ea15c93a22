// The one-process flow graph; see flow_graph.h.
#include "engine/run/flow_graph.h"

#include <cstddef>
#include <optional>
#include <utility>

#include <oneapi/tbb/flow_graph.h>
#include <oneapi/tbb/global_control.h>
#include <oneapi/tbb/task_arena.h>

namespace shearstudy {

namespace {

void run_graph_in_arena(StudySession& session, int threads, const SimulateRun& simulate, std::atomic<bool>& stop) {
  namespace flow = tbb::flow;
  flow::graph graph;
  flow::input_node<RunJob> source(graph, [&](tbb::flow_control& control) -> RunJob {
    std::optional<RunJob> job = session.next_job();
    if (!job) {
      control.stop();
      return {};
    }
    return std::move(*job);
  });
  flow::function_node<RunEvent, flow::continue_msg> writer(graph, flow::serial, [&](const RunEvent& event) {
    session.apply(event);
    return flow::continue_msg();
  });
  const RunReport report = [&writer](RunEvent event) { writer.try_put(std::move(event)); };
  const RunProgress progress = [&session](std::size_t index, double strain, double steady) {
    session.progress().update(index, strain, steady);
  };
  const RunSamples samples = [&session](std::size_t index, std::span<const Sample> so_far) {
    session.progress().samples(index, so_far);
  };
  // Rejecting: the source hands out a job only when a simulation slot is free, so that the order holds and
  // a stop leaves the rest of the jobs untouched.
  flow::function_node<RunJob, RunEvent, flow::rejecting> simulations(
      graph, static_cast<std::size_t>(threads),
      [&](const RunJob& job) { return execute_run(job, simulate, stop, report, progress, samples); });
  flow::make_edge(source, simulations);
  flow::make_edge(simulations, writer);
  session.progress().start_display();
  source.activate();
  graph.wait_for_all();
}

}  // namespace

void run_in_flow_graph(StudySession& session, int threads, const SimulateRun& simulate, std::atomic<bool>& stop) {
  // One thread more than simulations, in an arena of that size (the default arena has one slot per core, and
  // global_control alone would not enlarge it): the writer's short tasks then always find a free thread, so
  // a run's start and its checkpoints are written when they happen rather than when some simulation ends.
  // That thread sleeps between writes, so the simulations still use `threads` cores.
  const int arena_threads = threads + 1;
  tbb::global_control parallelism(tbb::global_control::max_allowed_parallelism,
                                  static_cast<std::size_t>(arena_threads));
  tbb::task_arena arena(arena_threads);
  arena.execute([&] { run_graph_in_arena(session, threads, simulate, stop); });
}

}  // namespace shearstudy
