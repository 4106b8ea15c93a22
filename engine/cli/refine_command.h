// `shearstudy refine`: rounds of (analyse the transition, propose new C values with propose_refinement of
// engine/analysis/refine.h, grow the study by a grid of them, run it with the ordinary study runner) until C_t's
// error is below the target or the budget or rounds are spent.
#pragma once

#include "engine/analysis/refine.h"
#include "engine/cli/commands.h"

namespace shearstudy {

// Exit statuses (docs/exit-status.md): 0 the target was met; 1 work was done and did not meet it (budget or
// rounds spent, nothing left to refine, the crossings disagreeing beyond what refinement can narrow, failed
// runs, a store failure mid-work); 2 bad input, nothing run (no or unusable database, unknown study or quantity,
// a quantity the study never measured, no C_t to refine toward, a study without a C x K* family, a --study-out
// refine may not write, another writer at work, a bad option); 130 interrupted.
int refine_command(const RefineOptions& options);
// The same with the study runner's test hooks (a stand-in simulation).
int refine_command(const RefineOptions& options, const StudyRunHooks& hooks);

}  // namespace shearstudy
