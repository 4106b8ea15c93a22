// The shearstudy command line: one subcommand per job. Parsing lives here; the work lives in engine/.
// Bad arguments give one line naming the flag and exit status 2.
#include <charconv>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <iostream>
#include <limits>
#include <string>

#include <CLI/CLI.hpp>
#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "engine/accuracy.h"
#include "engine/analysis.h"
#include "engine/refine.h"
#include "engine/run_simulation.h"
#include "engine/snapshot.h"
#include "engine/run/commands.h"
#ifdef SHEARSTUDY_WITH_MPI
#include "engine/run/mpi_transport.h"
#endif
#include "sim/packing.h"

namespace shearstudy {
namespace {

struct SimulateOptions {
  SceneParams scene;
  double box = 10.0;
  std::optional<double> strain;
  bool json = false;
};

// Validators whose messages say what is wrong. CLI11's Range calls a word "not in range" and prints its bounds
// with std::to_string (DBL_MAX in 309 digits); its unsigned conversion takes "-1" for 2^64 - 1.
CLI::Validator number_in(double lowest, double highest, const std::string& expected) {
  return CLI::Validator(
      [=](std::string& text) -> std::string {
        double value = 0;
        if (!CLI::detail::lexical_cast(text, value)) return fmt::format("'{}' is not a number", text);
        if (!std::isfinite(value) || value < lowest || value > highest)
          return fmt::format("expected {}, got {}", expected, text);
        return {};
      },
      expected);
}

CLI::Validator positive_number() {
  return number_in(std::numeric_limits<double>::min(), std::numeric_limits<double>::max(), "a number > 0");
}

CLI::Validator integer_in(long long lowest, long long highest) {
  const std::string expected = fmt::format("an integer in [{}, {}]", lowest, highest);
  return CLI::Validator(
      [=](std::string& text) -> std::string {
        long long value = 0;
        const auto [end, error] = std::from_chars(text.data(), text.data() + text.size(), value);
        if (error != std::errc() || end != text.data() + text.size())
          return fmt::format("'{}' is not a whole number", text);
        if (value < lowest || value > highest) return fmt::format("expected {}, got {}", expected, text);
        return {};
      },
      expected);
}

CLI::Validator unsigned_64() {
  return CLI::Validator(
      [](std::string& text) -> std::string {
        std::uint64_t value = 0;
        const auto [end, error] = std::from_chars(text.data(), text.data() + text.size(), value);
        if (error != std::errc() || end != text.data() + text.size())
          return fmt::format("expected a whole number in [0, 2^64), got {}", text);
        return {};
      },
      "an integer in [0, 2^64)");
}

const char* end_name(RunEnd end) {
  switch (end) {
    case RunEnd::converged: return "converged";
    case RunEnd::max_strain: return "not_converged";
    case RunEnd::fixed_strain: return "fixed_strain";
    case RunEnd::interrupted: return "interrupted";
    case RunEnd::failed: return "failed";
  }
  return "?";
}

int simulate_command(SimulateOptions o) {
  RunSpec spec;
  o.scene.box = {o.box, o.box, o.box};
  spec.scene = o.scene;
  RunControl control;
  control.fixed_strain = o.strain;
  const RunOutcome out = run_simulation(spec, control);
  if (out.end == RunEnd::failed) {
    std::fprintf(stderr, "shearstudy simulate: %s\n", out.error.c_str());
    return 1;
  }
  const auto& estimates = out.assessment.estimates;
  const double ledger_remainder =
      out.samples.empty() ? 0.0
                          : out.samples.back()[Quantity::E] - out.ledger.initial_energy -
                                (out.ledger.work_input - out.ledger.dissipated());
  if (o.json) {
    nlohmann::json j;
    j["N"] = out.particles;
    j["steps"] = out.steps;
    j["strain"] = out.strain;
    j["status"] = end_name(out.end);
    j["steady_state_start_strain"] = out.assessment.cut_strain;
    j["wall_s"] = {{"packing", out.packing_seconds}, {"shearing", out.shearing_seconds}};
    j["packing"] = {{"volume_fraction", out.packing.volume_fraction}, {"max_overlap", out.packing.max_overlap},
                    {"jammed", out.packing.jammed}};
    j["energy_balance"] = {{"mean", out.energy_balance.mean}, {"stderr", out.energy_balance.standard_error}};
    j["ledger_remainder_over_dissipated"] = ledger_remainder / out.ledger.dissipated();
    for (std::size_t q = 0; q < kQuantityCount; ++q)
      j["results"][std::string(kQuantities[q].name)] = {
          {"mean", estimates[q].mean}, {"stderr", estimates[q].standard_error}, {"n_eff", estimates[q].n_eff}};
    std::cout << j.dump(2) << "\n";
    return 0;
  }
  fmt::print("shearstudy simulate: C = {}, K* = {:g}, e = {}, mu = {}, box {} D, n_dt = {}, seed {}\n",
             o.scene.volume_fraction, o.scene.kstar, o.scene.restitution, o.scene.friction, o.box,
             o.scene.steps_per_contact, o.scene.seed);
  fmt::print("N = {}, packing: C = {:.6f}, largest overlap {:.3g} D{}\n", out.particles,
             out.packing.volume_fraction, out.packing.max_overlap, out.packing.jammed ? " (jammed, relaxed)" : "");
  fmt::print("{} steps, strain {:.3f} ({}), steady state from strain {:.2f}\n", out.steps, out.strain,
             end_name(out.end), out.assessment.cut_strain);
  fmt::print("wall time: packing {:.2f} s, shearing {:.2f} s ({:.3g} particle-steps/s)\n", out.packing_seconds,
             out.shearing_seconds, out.particles * static_cast<double>(out.steps) / out.shearing_seconds);
  fmt::print("energy balance (W - Gamma)/W = {:.4f} +- {:.4f}; ledger remainder / dissipated = {:.2e}\n",
             out.energy_balance.mean, out.energy_balance.standard_error, ledger_remainder / out.ledger.dissipated());
  fmt::print("\n{:<18} {:>12} {:>11} {:>8}\n", "quantity", "mean", "stderr", "n_eff");
  for (std::size_t q = 0; q < kQuantityCount; ++q)
    fmt::print("{:<18} {:>12.5g} {:>11.3g} {:>8.1f}\n", kQuantities[q].name, estimates[q].mean,
               estimates[q].standard_error, estimates[q].n_eff);
  return 0;
}

}  // namespace
}  // namespace shearstudy

int main(int argc, char** argv) {
  using namespace shearstudy;
  CLI::App app{"shearstudy: parameter studies of granular shear flow with DEM"};
  app.require_subcommand(1);

  SimulateOptions sim_options;
  std::uint64_t seed = 1;
  double strain = 0.0;
  CLI::App* simulate = app.add_subcommand("simulate", "run one simulation to steady state and print its averages");
  simulate->add_option("--C", sim_options.scene.volume_fraction, "volume fraction C")
      ->check(number_in(0.01, 0.65, "a volume fraction in [0.01, 0.65]"));
  simulate->add_option("--kstar", sim_options.scene.kstar, "dimensionless stiffness K*")
      ->check(positive_number());
  simulate->add_option("--e", sim_options.scene.restitution, "restitution e in (0, 1]")
      ->check(number_in(1e-6, 1.0, "a number in (0, 1]"));
  simulate->add_option("--mu", sim_options.scene.friction, "friction coefficient mu >= 0")
      ->check(number_in(0.0, 10.0, "a number in [0, 10]"));
  simulate->add_option("--strain", strain, "run exactly to this strain (default: until steady state)")
      ->check(positive_number());
  simulate->add_option("--box", sim_options.box, "cubic box side in mean diameters")
      ->check(number_in(3.0, 200.0, "a number of diameters in [3, 200]"));
  simulate->add_option("--polydispersity", sim_options.scene.polydispersity, "width of the diameter distribution")
      ->check(number_in(0.0, 0.5, "a number in [0, 0.5]"));
  simulate->add_option("--n-dt", sim_options.scene.steps_per_contact, "time steps per contact time")
      ->check(integer_in(kMinStepsPerContact, 100000));
  simulate->add_option("--seed", seed, "packing seed")->check(unsigned_64());
  simulate->add_flag("--contact-time", sim_options.scene.measure_contact_time,
                     "measure contact durations (the contact time number)");
  simulate->add_flag("--json", sim_options.json, "print one JSON object");

  RunCommandOptions run_options;
  CLI::App* run = app.add_subcommand("run", "run a study file into a results database (resumes where it stopped)");
  run->add_option("study", run_options.study_path, "study file (JSON)")->required();
  run->add_option("--db", run_options.db_path, "results database (SQLite)");
  run->add_option("--threads", run_options.threads, "simulations at once (default: all cores)")
      ->check(integer_in(1, 4096));
  run->add_flag("--yes", run_options.yes, "run studies of more than 10,000 runs");
  run->add_flag("--quiet", run_options.quiet, "print only the final summary");

  std::string validate_path;
  CLI::App* validate = app.add_subcommand("validate", "check a study file: number of runs and estimated cost");
  validate->add_option("study", validate_path, "study file (JSON)")->required();

  std::string status_db = "results.sqlite";
  CLI::App* status = app.add_subcommand("status", "what a results database holds: runs by status, cost left, failures");
  status->add_option("--db", status_db, "results database (SQLite)");

  AnalyzeOptions analyze_options;
  std::string analyze_study;
  CLI::App* analyze = app.add_subcommand("analyze", "analyses of a results database");
  analyze->require_subcommand(1);
  auto add_analysis = [&](const char* name, const char* what, bool has_quantity) {
    CLI::App* sub = analyze->add_subcommand(name, what);
    sub->add_option("--db", analyze_options.db_path, "results database (SQLite)")->required();
    sub->add_option("--study", analyze_study, "study name (default: every study in the database)");
    if (has_quantity) sub->add_option("--quantity", analyze_options.quantity, "quantity whose curves cross (default P)");
    sub->add_flag("--json", analyze_options.json, "print JSON");
    return sub;
  };
  CLI::App* transition = add_analysis("transition", "where P*(C) curves for different K* cross; regime exponents", true);
  CLI::App* sensitivity = add_analysis("sensitivity", "the paper's Figure 3 view around the reference state", false);
  CLI::App* balance = add_analysis("balance", "(W - Gamma)/W for every run; runs not closed within 3 error bars", false);
  CLI::App* accuracy = add_analysis("accuracy", "cost (particle-steps, wall time) against deviation from the most accurate setting", false);

  RefineOptions refine_options;
  std::string refine_study_out;
  CLI::App* refine = app.add_subcommand(
      "refine", "add C points where the transition is least certain, run them, repeat until C_t's error is small");
  refine->add_option("--db", refine_options.db_path, "results database (SQLite) holding the study")->required();
  refine->add_option("--study", refine_options.study, "study name")->required();
  refine->add_option("--target", refine_options.target, "stop once C_t's error is at most this (default 0.005)")
      ->check(positive_number());
  refine->add_option("--budget", refine_options.budget_runs, "new runs at most, over all rounds (default 40)")
      ->check(integer_in(1, 1000000));
  refine->add_option("--max-rounds", refine_options.max_rounds, "rounds at most (default 8)")
      ->check(integer_in(1, 1000));
  refine->add_option("--points-per-round", refine_options.points_per_round, "new C values per round (default 2)")
      ->check(integer_in(1, 100));
  refine->add_option("--min-spacing", refine_options.min_spacing,
                     "smallest distance of a new C from the existing ones (default 0.0025)")
      ->check(number_in(1e-6, 0.5, "a number in [1e-6, 0.5]"));
  refine->add_option("--quantity", refine_options.quantity, "quantity whose curves cross (default P)");
  refine->add_option("--threads", refine_options.threads, "simulations at once (default: all cores)")
      ->check(integer_in(1, 4096));
  refine->add_option("--study-out", refine_study_out,
                     "where the grown study file is written (default: DB-STEM.STUDY.refined.json beside the database)");
  refine->add_flag("--quiet", refine_options.quiet, "print only each round's summary");

  SnapshotOptions snapshot_options;
  double snapshot_box = 10.0;
  bool no_png = false;
  CLI::App* snapshot = app.add_subcommand("snapshot", "particle and contact-network snapshots (VTK XML, PNG)");
  snapshot->add_option("--C", snapshot_options.scene.volume_fraction, "volume fraction C")
      ->check(number_in(0.01, 0.65, "a volume fraction in [0.01, 0.65]"));
  snapshot->add_option("--kstar", snapshot_options.scene.kstar, "dimensionless stiffness K*")->check(positive_number());
  snapshot->add_option("--e", snapshot_options.scene.restitution, "restitution e in (0, 1]")
      ->check(number_in(1e-6, 1.0, "a number in (0, 1]"));
  snapshot->add_option("--mu", snapshot_options.scene.friction, "friction coefficient mu >= 0")
      ->check(number_in(0.0, 10.0, "a number in [0, 10]"));
  snapshot->add_option("--box", snapshot_box, "cubic box side in mean diameters")
      ->check(number_in(3.0, 200.0, "a number of diameters in [3, 200]"));
  snapshot->add_option("--n-dt", snapshot_options.scene.steps_per_contact, "time steps per contact time")
      ->check(integer_in(kMinStepsPerContact, 100000));
  snapshot->add_option("--seed", snapshot_options.scene.seed, "packing seed")->check(unsigned_64());
  snapshot->add_option("--strain", snapshot_options.strain, "strain of the first snapshot (default 20)");
  snapshot->add_option("--count", snapshot_options.count, "number of snapshots (default 1)");
  snapshot->add_option("--every", snapshot_options.every, "strain between snapshots (default 0.5)");
  snapshot->add_option("--out", snapshot_options.out_prefix, "file prefix (default: snapshot)");
  snapshot->add_flag("--no-png", no_png, "write the VTK files only");

  // CLI11 reports an unknown command only as "A subcommand is required".
  if (argc > 1 && argv[1][0] != '-') {
    std::string commands;
    bool known = false;
    for (const CLI::App* sub : app.get_subcommands([](const CLI::App*) { return true; })) {
      known = known || sub->get_name() == argv[1];
      commands += (commands.empty() ? "" : ", ") + sub->get_name();
    }
    if (!known) {
      std::fprintf(stderr, "shearstudy: unknown command '%s' (commands: %s)\n", argv[1], commands.c_str());
      return 2;
    }
  }
  try {
    app.parse(argc, argv);
  } catch (const CLI::CallForHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForAllHelp& e) {
    return app.exit(e);
  } catch (const CLI::ParseError& e) {
    std::string message = e.what();
    std::fprintf(stderr, "shearstudy: %s\n", message.c_str());
    return 2;
  }
  if (simulate->parsed()) {
    sim_options.scene.seed = seed;
    if (strain > 0.0) sim_options.strain = strain;
    return simulate_command(sim_options);
  }
  if (snapshot->parsed()) {
    snapshot_options.scene.box = {snapshot_box, snapshot_box, snapshot_box};
    snapshot_options.png = !no_png;
    return snapshot_command(snapshot_options);
  }
#ifdef SHEARSTUDY_WITH_MPI
  if (run->parsed()) return run_study_command_mpi(run_options);  // the plain path unless launched by mpirun/srun
#else
  if (run->parsed()) return run_study_command(run_options);
#endif
  if (refine->parsed()) {
    if (!refine_study_out.empty()) refine_options.study_out = refine_study_out;
    return refine_command(refine_options);
  }
  if (validate->parsed()) return validate_study_command(validate_path);
  if (status->parsed()) return status_command(status_db);
  if (analyze->parsed()) {
    if (!analyze_study.empty()) analyze_options.study = analyze_study;
    if (transition->parsed()) return analyze_transition_command(analyze_options);
    if (sensitivity->parsed()) return analyze_sensitivity_command(analyze_options);
    if (balance->parsed()) return analyze_balance_command(analyze_options);
    if (accuracy->parsed()) return analyze_accuracy_command(analyze_options);
  }
  return 2;
}
