// The launch decision of `shearstudy run` in a build with MPI (commands.h, run_study_command_mpi): started by an MPI
// launcher with more than one process, the study runs across the ranks (engine/run/mpi_transport.h) with rank 0's
// page bound here; otherwise in this process, as run_study_command.
#ifdef SHEARSTUDY_WITH_MPI

#include <algorithm>
#include <cstdlib>

#include <fmt/format.h>

#include "engine/cli/commands.h"
#include "engine/cli/run_page.h"
#include "engine/run/exit_status.h"
#include "engine/run/mpi_transport.h"

namespace shearstudy {

namespace {

bool started_by_mpi_launcher() {
  // OpenMPI's mpirun, PMIx launchers (srun --mpi=pmix, prterun), PMI-1/2 launchers (srun --mpi=pmi2, Hydra).
  for (const char* name : {"OMPI_COMM_WORLD_SIZE", "PMIX_RANK", "PMI_RANK", "PMI_SIZE"})
    if (std::getenv(name)) return true;
  return false;
}

// The number of tasks srun started for this job step (1 if srun did not start this process).
long slurm_step_tasks() {
  const char* text = std::getenv("SLURM_STEP_NUM_TASKS");
  return text ? std::max(1L, std::strtol(text, nullptr, 10)) : 1;
}

int refuse_tasks_without_mpi(long tasks) {
  fmt::print(stderr,
             "shearstudy: started by srun as one of {} tasks without an MPI launch environment, so each task would "
             "run the whole study: launch with `srun --mpi=pmix` (see `srun --mpi=list`), or with one task\n",
             tasks);
  return exit_status::usage;
}

// One process: run_study_command, unless srun started several tasks that would each run the whole study.
int run_in_one_process(const RunCommandOptions& options) {
  if (const long tasks = slurm_step_tasks(); tasks > 1) return refuse_tasks_without_mpi(tasks);
  return run_study_command(options);
}

}  // namespace

int run_study_command_mpi(const RunCommandOptions& options) {
  if (!started_by_mpi_launcher()) return run_in_one_process(options);
  RunPage page(options);
  const std::optional<int> status = run_study_across_ranks(options, page.hooks());
  return status ? *status : run_in_one_process(options);
}

}  // namespace shearstudy

#endif  // SHEARSTUDY_WITH_MPI
