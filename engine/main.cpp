// The shearstudy command line: one subcommand per job. Parsing lives here; the work lives in engine/.
// Bad arguments give one line naming the flag and exit status 2.
#include <cstdio>
#include <iostream>
#include <string>

#include <CLI/CLI.hpp>
#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "engine/analysis.h"
#include "engine/run_simulation.h"
#include "engine/snapshot.h"
#include "engine/study_runner.h"
#include "sim/packing.h"

namespace shearstudy {
namespace {

struct SimulateOptions {
  SceneParams scene;
  double box = 10.0;
  std::optional<double> strain;
  bool json = false;
};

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
  simulate->add_option("--C", sim_options.scene.volume_fraction, "volume fraction C")->check(CLI::Range(0.01, 0.65));
  simulate->add_option("--kstar", sim_options.scene.kstar, "dimensionless stiffness K*")
      ->check(CLI::PositiveNumber);
  simulate->add_option("--e", sim_options.scene.restitution, "restitution e in (0, 1]")
      ->check(CLI::Range(1e-6, 1.0));
  simulate->add_option("--mu", sim_options.scene.friction, "friction coefficient mu >= 0")
      ->check(CLI::Range(0.0, 10.0));
  simulate->add_option("--strain", strain, "run exactly to this strain (default: until steady state)")
      ->check(CLI::PositiveNumber);
  simulate->add_option("--box", sim_options.box, "cubic box side in mean diameters")->check(CLI::Range(3.0, 200.0));
  simulate->add_option("--polydispersity", sim_options.scene.polydispersity, "width of the diameter distribution")
      ->check(CLI::Range(0.0, 0.5));
  simulate->add_option("--n-dt", sim_options.scene.steps_per_contact, "time steps per contact time")
      ->check(CLI::Range(kMinStepsPerContact, 100000));
  simulate->add_option("--seed", seed, "packing seed");
  simulate->add_flag("--contact-time", sim_options.scene.measure_contact_time,
                     "measure contact durations (the contact time number)");
  simulate->add_flag("--json", sim_options.json, "print one JSON object");

  RunCommandOptions run_options;
  CLI::App* run = app.add_subcommand("run", "run a study file into a results database (resumes where it stopped)");
  run->add_option("study", run_options.study_path, "study file (JSON)")->required();
  run->add_option("--db", run_options.db_path, "results database (SQLite)");
  run->add_option("--threads", run_options.threads, "simulations at once (default: all cores)")
      ->check(CLI::Range(1, 4096));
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

  SnapshotOptions snapshot_options;
  double snapshot_box = 10.0;
  bool no_png = false;
  CLI::App* snapshot = app.add_subcommand("snapshot", "particle and contact-network snapshots (VTK XML, PNG)");
  snapshot->add_option("--C", snapshot_options.scene.volume_fraction, "volume fraction C")->check(CLI::Range(0.01, 0.65));
  snapshot->add_option("--kstar", snapshot_options.scene.kstar, "dimensionless stiffness K*")->check(CLI::PositiveNumber);
  snapshot->add_option("--e", snapshot_options.scene.restitution, "restitution e in (0, 1]")->check(CLI::Range(1e-6, 1.0));
  snapshot->add_option("--mu", snapshot_options.scene.friction, "friction coefficient mu >= 0")->check(CLI::Range(0.0, 10.0));
  snapshot->add_option("--box", snapshot_box, "cubic box side in mean diameters")->check(CLI::Range(3.0, 200.0));
  snapshot->add_option("--n-dt", snapshot_options.scene.steps_per_contact, "time steps per contact time")
      ->check(CLI::Range(kMinStepsPerContact, 100000));
  snapshot->add_option("--seed", snapshot_options.scene.seed, "packing seed");
  snapshot->add_option("--strain", snapshot_options.strain, "strain of the first snapshot (default 20)");
  snapshot->add_option("--count", snapshot_options.count, "number of snapshots (default 1)");
  snapshot->add_option("--every", snapshot_options.every, "strain between snapshots (default 0.5)");
  snapshot->add_option("--out", snapshot_options.out_prefix, "file prefix (default: snapshot)");
  snapshot->add_flag("--no-png", no_png, "write the VTK files only");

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
  if (run->parsed()) return run_study_command(run_options);
  if (validate->parsed()) return validate_study_command(validate_path);
  if (status->parsed()) return status_command(status_db);
  if (analyze->parsed()) {
    if (!analyze_study.empty()) analyze_options.study = analyze_study;
    if (transition->parsed()) return analyze_transition_command(analyze_options);
    if (sensitivity->parsed()) return analyze_sensitivity_command(analyze_options);
    if (balance->parsed()) return analyze_balance_command(analyze_options);
  }
  return 2;
}
