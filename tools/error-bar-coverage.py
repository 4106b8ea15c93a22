#!/usr/bin/python3
"""Error-bar coverage of early-stopped runs on real DEM series: replays the stopping rule (assess_steady_state,
a check every check_interval_strain) on many independent stretches of one long fixed-strain run per state and
compares each stopped run's means with the long run's, before and after the fix of engine/run/statistics.cpp.

    tools/error-bar-coverage.py [--build build] [--dir DIR] [--strain 1000] [--stride 10]
        [--states 0.6:1e4,0.4:1e4,0.65:1e4] [--fresh 8 [--fresh-strain 60]] [--before bec0bdf]

For each state C:K* (e = 0.7, mu = 0.5, box 10 D, default sampling) it runs one simulation to --strain with
every sample kept (a small driver linked against the build's libraries; nice -n 10, one at a time; skipped when
DIR already holds the series). Stretches start every --stride strain units after strain 20 (the start-up
transient) and each is treated as a run of its own: the rule sees it sample by sample and stops it, as
run_simulation would. Per key quantity it prints z = (stopped mean - long mean) / sqrt(se^2 + se_long^2)
summarised as sqrt(mean z^2) (the scatter over the error bar; 1 if honest) and the fraction with |z| <= 1 (68%
if honest), and the mean strain at which the rule stopped (the cost). "before" compiles engine/run/statistics.cpp of
commit --before, "after" the working tree's. Stretches overlap when the rule runs longer than --stride, so
neighbouring z are correlated; the sampling uncertainty of sqrt(mean z^2) is about 1/sqrt(2 m) for m
independent stretches (~0.1 at m = 50), and the six quantities of one stretch move together.
Stretches start in the steady state, so they test the error bar and the stopping rule, not the transient cut;
--fresh adds runs from new packings (seeds seed + 100 (state + 1) + run), each replayed from strain 0 with its
start-up transient and judged against the same long run, which tests what the cut leaves behind.
Cost (2 shared cores): C = 0.6 about 10 min per 1000 strain, C = 0.65 about 15, C = 0.4 about 2; a fresh run of
60 strain at C = 0.6 about 1.5 min.
Exit status: 0 done, 2 could not build or run.
"""

import argparse
import math
import os
import subprocess
import sys
import tempfile

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
KEY_QUANTITIES = ["W", "Gamma", "P", "E", "sigma_xy", "sigma_yy"]  # kKeyQuantities of sim/quantities.h

# Runs one scene to a fixed strain with run_simulation and writes every sample: uint64 count, uint64 number of
# quantities, then per sample the strain and the values as float64.
GENERATE_CPP = r"""
#include <cstdio>
#include <cstdlib>
#include "engine/run/run_simulation.h"
using namespace shearstudy;
int main(int argc, char** argv) {
  if (argc != 6) { std::fprintf(stderr, "usage: generate C kstar strain seed out\n"); return 2; }
  RunSpec spec;
  spec.scene.volume_fraction = std::atof(argv[1]);
  spec.scene.kstar = std::atof(argv[2]);
  spec.scene.restitution = 0.7;
  spec.scene.friction = 0.5;
  spec.scene.box = {10.0, 10.0, 10.0};
  spec.scene.seed = std::strtoull(argv[4], nullptr, 10);
  RunControl control;
  control.fixed_strain = std::atof(argv[3]);
  const RunOutcome out = run_simulation(spec, control);
  if (out.end == RunEnd::failed) { std::fprintf(stderr, "failed: %s\n", out.error.c_str()); return 1; }
  FILE* f = std::fopen(argv[5], "wb");
  const std::uint64_t n = out.samples.size(), q = kQuantityCount;
  std::fwrite(&n, 8, 1, f);
  std::fwrite(&q, 8, 1, f);
  for (const Sample& s : out.samples) { std::fwrite(&s.strain, 8, 1, f); std::fwrite(s.values.data(), 8, q, f); }
  std::fclose(f);
  std::fprintf(stderr, "N = %zu, strain %g, %zu samples, shearing %.0f s\n", out.particles, out.strain,
               out.samples.size(), out.shearing_seconds);
}
"""

# Replays the stopping rule on stretches of a stored series. Prints one line per stretch: the stop strain, whether
# it converged, then per key quantity the stopped mean and standard error; a first line gives the long run's
# mean and block standard error (20 blocks) per key quantity.
REPLAY_CPP = r"""
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <vector>
#include "engine/run/statistics.h"
using namespace shearstudy;
std::vector<Sample> load(const char* path) {
  FILE* f = std::fopen(path, "rb");
  std::uint64_t n = 0, q = 0;
  if (!f || std::fread(&n, 8, 1, f) != 1 || std::fread(&q, 8, 1, f) != 1 || q > kQuantityCount) std::exit(2);
  std::vector<Sample> all(n);
  for (auto& s : all)
    if (std::fread(&s.strain, 8, 1, f) != 1 || std::fread(s.values.data(), 8, q, f) != q) std::exit(2);
  std::fclose(f);
  return all;
}
// replay SERIES SKIP STRIDE [REFERENCE]: stretches of SERIES every STRIDE from SKIP (STRIDE 0: one stretch from
// SKIP), judged against REFERENCE (default SERIES itself) after strain 20.
int main(int argc, char** argv) {
  const std::vector<Sample> all = load(argv[1]);
  const std::vector<Sample> reference = argc > 4 ? load(argv[4]) : all;
  const std::size_t n = all.size();
  const double skip = std::atof(argv[2]), stride = std::atof(argv[3]);
  const double interval = all[1].strain - all[0].strain;
  const SteadyStateSettings settings;
  const std::size_t per_check = std::llround(settings.check_interval_strain / interval);
  const std::size_t max_n = std::llround(settings.max_strain / interval);
  const std::size_t first = std::llround(skip / interval), step = std::llround(stride / interval);
  std::printf("reference");
  for (Quantity k : kKeyQuantities) {
    std::vector<double> v;
    for (std::size_t i = std::llround(20.0 / interval); i < reference.size(); ++i) v.push_back(reference[i][k]);
    std::printf(" %.10g %.10g", estimate(v).mean, block_standard_error(v, 20));
  }
  std::printf("\n");
  std::vector<Sample> run;
  for (std::size_t start = first;; start += step) {
    bool done = false;
    for (std::size_t m = per_check; !done; m = std::min(m + per_check, max_n)) {
      bool last = m == max_n;
      if (start + m > n) {
        if (step > 0 || m == per_check) return 0;
        m = n - start;  // a fresh run shorter than the rule needed: judged where it ends, as not converged
        last = true;
      }
      run.assign(all.begin() + start, all.begin() + start + m);
      for (std::size_t i = 0; i < m; ++i) run[i].strain = interval * static_cast<double>(i + 1);
      const SteadyStateAssessment a = assess_steady_state(run, settings);
      if (!a.converged && !last) continue;
      std::printf("stretch %.6g %d", run.back().strain, a.converged ? 1 : 0);
      for (Quantity k : kKeyQuantities) {
        const Estimate& e = a.estimates[static_cast<std::size_t>(k)];
        std::printf(" %.10g %.10g", e.mean, e.standard_error);
      }
      std::printf("\n");
      done = true;
    }
    if (step == 0) return 0;
  }
}
"""


def run(command, **kwargs):
    result = subprocess.run(command, **kwargs)
    if result.returncode != 0:
        sys.exit(f"error-bar-coverage: {' '.join(command)} exited with {result.returncode}")
    return result


def compile_replay(work, statistics_cpp, header_dir, name):
    source = os.path.join(work, "replay.cpp")
    with open(source, "w") as f:
        f.write(REPLAY_CPP)
    binary = os.path.join(work, name)
    run(["g++", "-std=c++20", "-O2", f"-I{header_dir}", f"-I{ROOT}", source, statistics_cpp, "-lfmt", "-o", binary])
    return binary


def summarise(lines):
    reference = [float(v) for v in lines[0].split()[1:]]
    stretches = [[float(v) for v in line.split()[1:]] for line in lines[1:]]
    rows = {}
    for i, q in enumerate(KEY_QUANTITIES):
        ref, ref_se = reference[2 * i], reference[2 * i + 1]
        zs = [(s[2 + 2 * i] - ref) / math.hypot(s[3 + 2 * i], ref_se) for s in stretches]
        rows[q] = (math.sqrt(sum(z * z for z in zs) / len(zs)), sum(abs(z) <= 1 for z in zs) / len(zs))
    strain = sum(s[0] for s in stretches) / len(stretches)
    not_converged = sum(1 for s in stretches if s[1] == 0)
    return len(stretches), strain, not_converged, rows


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--build", default=os.path.join(ROOT, "build"),
                        help="CMake build directory with libshearstudy_engine.a and libshearstudy_sim.a")
    parser.add_argument("--dir", default=None, help="where the series and binaries go (default: temporary)")
    parser.add_argument("--strain", type=float, default=1000.0, help="length of each long run")
    parser.add_argument("--stride", type=float, default=10.0, help="strain between the starts of the stretches")
    parser.add_argument("--states", default="0.6:1e4,0.4:1e4,0.65:1e4", help="comma-separated C:K* pairs")
    parser.add_argument("--seed", type=int, default=7001, help="packing seed of the first state (+1 per state)")
    parser.add_argument("--fresh", type=int, default=0,
                        help="also this many runs per state from fresh packings (other seeds), each stopped by the "
                             "rule from its start, transient included, and judged against the long run")
    parser.add_argument("--fresh-strain", type=float, default=60.0, help="length of each fresh run")
    parser.add_argument("--before", default="bec0bdf",
                        help="commit whose engine/statistics.* is the rule before the fix")
    args = parser.parse_args()

    work = args.dir or tempfile.mkdtemp(prefix="shearstudy-coverage-")
    os.makedirs(work, exist_ok=True)
    libs = [os.path.join(args.build, "libshearstudy_engine.a"), os.path.join(args.build, "libshearstudy_sim.a")]
    for lib in libs:
        if not os.path.exists(lib):
            print(f"error-bar-coverage: {lib} missing; build first (cmake --build {args.build})", file=sys.stderr)
            return 2

    # The rule before the fix: that commit's statistics.h and .cpp in a directory searched before the tree.
    before_dir = os.path.join(work, "before")
    os.makedirs(os.path.join(before_dir, "engine"), exist_ok=True)
    for name in ("statistics.h", "statistics.cpp"):
        text = run(["git", "-C", ROOT, "show", f"{args.before}:engine/{name}"], capture_output=True, text=True).stdout
        with open(os.path.join(before_dir, "engine", name), "w") as f:
            f.write(text)
    replays = {"before": compile_replay(work, os.path.join(before_dir, "engine", "statistics.cpp"), before_dir,
                                        "replay-before"),
               "after": compile_replay(work, os.path.join(ROOT, "engine", "statistics.cpp"), ROOT, "replay-after")}

    generator = os.path.join(work, "generate")

    def ensure_generator():
        # Built on first need, by the long runs or the fresh ones (a directory may already hold the long runs).
        if not os.path.exists(generator):
            source = os.path.join(work, "generate.cpp")
            with open(source, "w") as f:
                f.write(GENERATE_CPP)
            run(["g++", "-std=c++20", "-O2", f"-I{ROOT}", source] + libs +
                ["-ltbb", "-lsqlite3", "-lfmt", "-pthread", "-o", generator])

    states = [tuple(float(v) for v in s.split(":")) for s in args.states.split(",")]
    for i, (c, kstar) in enumerate(states):
        series = os.path.join(work, f"C{c:g}_K{kstar:g}_strain{args.strain:g}.bin")
        if os.path.exists(series):
            continue
        ensure_generator()
        print(f"$ nice -n 10 generate C = {c:g}, K* = {kstar:g} to strain {args.strain:g}", flush=True)
        run(["nice", "-n", "10", generator, str(c), str(kstar), str(args.strain), str(args.seed + i), series])

    print(f"\nstopping rule replayed on stretches every {args.stride:g} strain of one run per state to strain "
          f"{args.strain:g} (box 10 D, e = 0.7, mu = 0.5); per key quantity sqrt(mean z^2) / coverage of +-1 se")
    header = f"{'C':>5} {'K*':>6} {'rule':<7} {'runs':>5} {'strain':>7}" + "".join(f" {q:>11}" for q in KEY_QUANTITIES)
    print(header + f" {'pooled':>11}")
    for c, kstar in states:
        series = os.path.join(work, f"C{c:g}_K{kstar:g}_strain{args.strain:g}.bin")
        for label, binary in replays.items():
            out = run(["nice", "-n", "10", binary, series, "20", str(args.stride)], capture_output=True, text=True)
            m, strain, not_converged, rows = summarise(out.stdout.strip().splitlines())
            line = f"{c:>5g} {kstar:>6g} {label:<7} {m:>5} {strain:>7.1f}"
            line += "".join(f" {rows[q][0]:>5.2f}/{rows[q][1]:.2f}" for q in KEY_QUANTITIES)
            pooled = (math.sqrt(sum(r[0] ** 2 for r in rows.values()) / len(rows)),
                      sum(r[1] for r in rows.values()) / len(rows))
            line += f" {pooled[0]:>5.2f}/{pooled[1]:.2f}"
            if not_converged:
                line += f"  ({not_converged} reached max_strain)"
            print(line, flush=True)
    if args.fresh:
        print(f"\nfresh runs: {args.fresh} per state from new packings, the rule from strain 0 (start-up transient "
              f"included), judged against the long run; pooled over the key quantities")
        print(f"{'C':>5} {'K*':>6} {'rule':<7} {'runs':>5} {'strain':>7} {'pooled':>11}")
        for i, (c, kstar) in enumerate(states):
            series = os.path.join(work, f"C{c:g}_K{kstar:g}_strain{args.strain:g}.bin")
            runs = []
            for r in range(args.fresh):
                path = os.path.join(work, f"fresh_C{c:g}_K{kstar:g}_{r}_strain{args.fresh_strain:g}.bin")
                if not os.path.exists(path):
                    ensure_generator()
                    print(f"$ nice -n 10 generate C = {c:g}, K* = {kstar:g} fresh run {r}", flush=True)
                    run(["nice", "-n", "10", generator, str(c), str(kstar), str(args.fresh_strain),
                         str(args.seed + 100 * (i + 1) + r), path])
                runs.append(path)
            for label, binary in replays.items():
                lines = []
                for path in runs:
                    out = run([binary, path, "0", "0", series], capture_output=True, text=True).stdout.splitlines()
                    lines = lines or out[:1]
                    lines += out[1:]
                m, strain, not_converged, rows = summarise(lines)
                pooled = (math.sqrt(sum(r[0] ** 2 for r in rows.values()) / len(rows)),
                          sum(r[1] for r in rows.values()) / len(rows))
                print(f"{c:>5g} {kstar:>6g} {label:<7} {m:>5} {strain:>7.1f} {pooled[0]:>5.2f}/{pooled[1]:.2f}"
                      + (f"  ({not_converged} did not converge within the run)" if not_converged else ""),
                      flush=True)
    print(f"series and binaries in {work}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
