// Writes the seed corpus of tests/fuzz/fuzz_checkpoint.cpp into a directory: a real checkpoint of fuzz_run_spec()'s
// run at strain 0.25, once for each of the target's modes (a stored blob, a payload to seal, a bare state), and
// the same payload stored unsealed as a checkpoint of the format before the envelope. Usage: fuzz_checkpoint_seeds DIR
#include <atomic>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <optional>
#include <string>

#include "engine/run/checkpoint.h"
#include "engine/run/run_simulation.h"
#include "tests/fuzz/fuzz_spec.h"

using namespace shearstudy;

int main(int argc, char** argv) {
  if (argc != 2) {
    std::fprintf(stderr, "usage: fuzz_checkpoint_seeds DIR\n");
    return 2;
  }
  const std::filesystem::path dir = argv[1];
  std::filesystem::create_directories(dir);
  std::optional<RunCheckpoint> taken;
  std::atomic<bool> stop{false};
  RunControl control;
  control.stop_requested = &stop;
  control.on_progress = [&](double strain, const SteadyStateAssessment&) {
    if (strain >= 0.25) stop.store(true);
  };
  control.on_checkpoint = [&](const RunCheckpoint& c) { taken = c; };
  const RunOutcome outcome = run_simulation(fuzz_run_spec(), control);
  if (outcome.end != RunEnd::interrupted || !taken) {
    std::fprintf(stderr, "fuzz_checkpoint_seeds: the run was not interrupted: %s\n", outcome.error.c_str());
    return 1;
  }
  const std::string sealed = taken->serialize();
  const std::string payload(unseal_checkpoint(sealed).payload);
  auto write = [&](const char* name, char mode, const std::string& bytes) {
    std::ofstream(dir / name, std::ios::binary) << mode << bytes;
  };
  write("stored", '\0', sealed);
  write("payload", '\1', payload);
  write("state", '\2', taken->simulation_state);
  write("unsealed", '\0', payload);
  std::printf("wrote 4 seeds (%zu bytes sealed) into %s\n", sealed.size(), dir.c_str());
  return 0;
}
