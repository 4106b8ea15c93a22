// The events of one run, as a study session sees them, whichever executor ran it: a run is handed out as a
// RunJob and reports RunStarted, RunCheckpointed and RunNote events while it runs, then exactly one end
// (finished, failed, interrupted, or not started). The one-process flow graph passes them to its writer node as
// they are; the MPI transport sends the same types across ranks (mpi_transport.cpp serialises them).
#pragma once

#include <cstddef>
#include <cstdint>
#include <optional>
#include <string>
#include <variant>

#include "engine/study/run_spec.h"
#include "engine/store/store.h"

namespace shearstudy {

// A run to do: its index in the study, its row in the store, and where an interrupted run continues from.
struct RunJob {
  std::size_t index = 0;
  std::int64_t run_id = 0;
  RunSpec spec;
  std::optional<std::string> checkpoint;  // RunCheckpoint::serialize() of its last checkpoint, if it has one
};

struct RunStarted {
  std::size_t index = 0;
  std::optional<double> resumed_at;  // the strain of the checkpoint it continues from
};
struct RunCheckpointed {
  std::size_t index = 0;
  double strain = 0;
  std::int64_t steps = 0;
  std::string state;  // RunCheckpoint::serialize()
};
// Something to tell the user about a run that does not end it ("its checkpoint cannot be read ...").
struct RunNote {
  std::size_t index = 0;
  std::string text;
};
struct RunFinished {
  std::size_t index = 0;
  FinishedRun run;
  double wall_s = 0;  // this session's
};
struct RunFailed {
  std::size_t index = 0;
  std::string reason;
  std::int64_t steps = 0;
  double strain = 0;
  double wall_s = 0;
};
struct RunInterrupted {
  std::size_t index = 0;
  double strain = 0;
  double wall_s = 0;
};
// A job handed out just before a stop was requested, and not started: its row stays as it was.
struct RunNotStarted {
  std::size_t index = 0;
};

using RunEvent =
    std::variant<RunStarted, RunCheckpointed, RunNote, RunFinished, RunFailed, RunInterrupted, RunNotStarted>;

// True for the events that end a run (the last a run reports).
inline bool is_run_end(const RunEvent& event) {
  return std::holds_alternative<RunFinished>(event) || std::holds_alternative<RunFailed>(event) ||
         std::holds_alternative<RunInterrupted>(event) || std::holds_alternative<RunNotStarted>(event);
}

inline std::size_t run_index(const RunEvent& event) {
  return std::visit([](const auto& e) { return e.index; }, event);
}

// For std::visit with one lambda per event type.
template <class... F>
struct Overloaded : F... {
  using F::operator()...;
};
template <class... F>
Overloaded(F...) -> Overloaded<F...>;  // clang 14 does not deduce aggregate bases (C++20 P1816) by itself

}  // namespace shearstudy
