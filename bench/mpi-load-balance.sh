#!/usr/bin/env bash
# Load balance of `shearstudy run` under MPI: a study whose runs differ a hundredfold in cost (K* from 1e2 to 1e6,
# every run to the same strain in a small box) on R ranks of one simulation thread each. Prints the makespan
# against the ideal (the sum of the run times / workers) and against the longest run, what greedy scheduling of
# the same run times in the driver's order (most expensive first) would give, and each rank's busy time.
#   bench/mpi-load-balance.sh [RANKS]      (default 2; environment: SHEARSTUDY, MPIEXEC, BOX, STRAIN)
# Needs the MPI build (cmake -S . -B build-mpi -DSHEARSTUDY_MPI=ON). Give it as many cores as ranks: on a
# shared or oversubscribed machine the run times stretch, and the numbers say more about the machine.
set -euo pipefail
cd "$(dirname "$0")/.."

ranks=${1:-2}
binary=${SHEARSTUDY:-build-mpi/shearstudy}
mpiexec=${MPIEXEC:-mpiexec}
box=${BOX:-4}
strain=${STRAIN:-16}
# Debian's python3, which has what tools/setup.sh installs; the first python3 on PATH may be another (pyenv).
python=/usr/bin/python3; [[ -x $python ]] || python=python3

[ -x "$binary" ] || { echo "no MPI build at $binary: cmake -S . -B build-mpi -DSHEARSTUDY_MPI=ON && cmake --build build-mpi -j" >&2; exit 2; }
if [ "$ranks" -gt "$(nproc)" ]; then
  echo "note: $ranks ranks on $(nproc) cores: oversubscribed, the times below are the machine's, not the schedule's" >&2
fi

work=$(mktemp -d "${TMPDIR:-/tmp}/shearstudy-load-balance.XXXXXX")
trap 'rm -rf "$work"' EXIT

# min_strain = max_strain: no run stops early, so a run's cost is set by its K* (steps per strain ~ sqrt(K*)) and
# its N: the steps per run of the ten points x two replicas span a factor of 100.
cat > "$work/study.json" <<EOF
{
  "name": "load-balance",
  "description": "Runs of very unequal cost for the MPI load-balance benchmark (bench/mpi-load-balance.sh).",
  "base": {"box": $box, "e": 0.7, "mu": 0.5, "min_strain": $strain, "max_strain": $strain},
  "grids": [{"C": [0.5, 0.6], "kstar": [1e2, 1e3, 1e4, 1e5, 1e6]}],
  "replicas": 2
}
EOF
"$binary" validate "$work/study.json"

root_flag=()
[ "$(id -u)" = 0 ] && root_flag=(--allow-run-as-root)
start=$(date +%s.%N)
"$mpiexec" "${root_flag[@]}" --oversubscribe -n "$ranks" \
  "$binary" run "$work/study.json" --db "$work/results.sqlite" --threads 1 >"$work/summary.txt" 2>"$work/progress.log"
end=$(date +%s.%N)
cat "$work/summary.txt"
# The fixed cost of a job: the same command again, with nothing left to run (MPI start-up, the store, exit).
again=$(date +%s.%N)
"$mpiexec" "${root_flag[@]}" --oversubscribe -n "$ranks" \
  "$binary" run "$work/study.json" --db "$work/results.sqlite" --threads 1 >/dev/null 2>&1
again_end=$(date +%s.%N)

"$python" - "$work" "$ranks" "$start" "$end" "$again" "$again_end" <<'PY'
import collections, heapq, re, sqlite3, sys

work, ranks = sys.argv[1], int(sys.argv[2])
start, end, again, again_end = map(float, sys.argv[3:7])
fixed = again_end - again
makespan = end - start
db = sqlite3.connect(f"{work}/results.sqlite")
runs = db.execute("select C, kstar, replica, N, steps, wall_packing_s + wall_shearing_s from runs "
                  "where status in ('done', 'not_converged')").fetchall()
if len(runs) != 20:
    sys.exit(f"only {len(runs)} of 20 runs finished: see {work}/progress.log")
workers = ranks  # one simulation thread per rank, rank 0 included
times = [r[5] for r in runs]
total, longest = sum(times), max(times)
ideal = total / workers

# Greedy list scheduling of the measured times in the driver's order (estimated cost: K*, then N), each run to
# the worker that frees first: what the schedule allows, before MPI start-up and messaging.
order = sorted(runs, key=lambda r: (r[1], r[3]), reverse=True)
free = [0.0] * workers
for r in order:
    heapq.heappush(free, heapq.heappop(free) + r[5])
greedy = max(free)

print(f"\n{len(runs)} runs on {ranks} ranks x 1 thread (box {db.execute('select box_a from runs').fetchone()[0]:g} D)")
print(f"{'K*':>8} {'runs':>5} {'mean N':>7} {'steps':>8} {'mean run time':>14}")
by_kstar = collections.defaultdict(list)
for r in runs:
    by_kstar[r[1]].append(r)
for kstar in sorted(by_kstar):
    rs = by_kstar[kstar]
    print(f"{kstar:>8.0e} {len(rs):>5} {sum(r[3] for r in rs) / len(rs):>7.0f} {rs[0][4]:>8} "
          f"{sum(r[5] for r in rs) / len(rs):>12.2f} s")
print(f"\nsum of run times          {total:8.2f} s  (longest run {longest:.2f} s)")
print(f"ideal: sum / {workers} workers    {ideal:8.2f} s")
print(f"greedy, most expensive 1st {greedy:7.2f} s  (same run times, no overhead)")
print(f"makespan (mpiexec wall)   {makespan:8.2f} s  (packings included)")
print(f"  of which a job's fixed cost {fixed:5.2f} s  (the same command with nothing left to run)")
print(f"makespan / ideal          {makespan / ideal:8.3f}  ({(makespan - fixed) / ideal:.3f} without the fixed cost)")
print(f"makespan / max(ideal, longest run) {makespan / max(ideal, longest):.3f}")

busy = collections.defaultdict(float)
for line in open(f"{work}/progress.log"):
    m = re.search(r"; ([0-9.]+) s on rank (\d+)$", line.strip())
    if m:
        busy[int(m.group(2))] += float(m.group(1))
print("busy time per rank (from the progress lines): " +
      ", ".join(f"rank {r} {busy[r]:.1f} s" for r in sorted(busy)))
PY
