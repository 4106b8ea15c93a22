#!/usr/bin/env bash
# What `run --serve` with the page open costs a study: runs the same study with and without --serve into fresh
# databases, the served one with a poller that fetches every view of the page once a second (what a browser left
# open on it asks, every API answer included), and prints each run's throughput (particle-steps per second of wall
# time; both do the same work, their results are compared bitwise) and their ratio. The issue's bar: at most 2%
# slower. Pairs alternate which run goes first; on a shared machine the ratio says more about the machine.
#   bench/serve-overhead.sh [--study studies/quick.json] [--threads 2] [--pairs 1] [--bar 0.02]
# Environment: SHEARSTUDY (default build/shearstudy). Exit status 1 when the median slowdown is above the bar.
set -euo pipefail

root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
binary=${SHEARSTUDY:-$root/build/shearstudy}
# Debian's python3, which has what tools/setup.sh installs; the first python3 on PATH may be another (pyenv).
python=/usr/bin/python3; [[ -x $python ]] || python=python3
study=$root/studies/quick.json
threads=$(nproc)
pairs=1
bar=0.02
while [[ $# -gt 0 ]]; do
  case $1 in
    --study) study=$2; shift 2 ;;
    --threads) threads=$2; shift 2 ;;
    --pairs) pairs=$2; shift 2 ;;
    --bar) bar=$2; shift 2 ;;
    *) echo "usage: $0 [--study FILE] [--threads N] [--pairs N] [--bar 0.02]" >&2; exit 2 ;;
  esac
done
[[ -x $binary ]] || { echo "serve-overhead: no $binary (build first, or set SHEARSTUDY)" >&2; exit 2; }

work=$(mktemp -d "${TMPDIR:-/tmp}/shearstudy-serve-overhead.XXXXXX")
trap 'rm -rf "$work"' EXIT

# The page's requests, once a second, until the server stops answering: every view's endpoints, and one run's
# series for each running run. Straight to 127.0.0.1, never through a proxy of the environment.
cat > "$work/poller.py" <<'PY'
import json, sys, time, urllib.request
port = int(sys.argv[1])
opener = urllib.request.build_opener(urllib.request.ProxyHandler({}))
def get(path):
    with opener.open(f"http://127.0.0.1:{port}{path}", timeout=30) as response:
        return response.read()
requests = 0
while True:
    started = time.monotonic()
    try:
        for path in ["/", "/app.js", "/api/control", "/api/quantities", "/api/study?study=1", "/api/runs?study=1",
                     "/api/provenance?study=1", "/api/transition?study=1&quantity=P", "/api/sensitivity?study=1"]:
            body = get(path)
            requests += 1
            if path.startswith("/api/runs"):
                for run in json.loads(body)["runs"]:
                    if run["live"] is not None:
                        get(f"/api/run?id={run['id']}")
                        requests += 1
    except OSError:
        break  # the study has ended
    time.sleep(max(0.0, 1.0 - (time.monotonic() - started)))
print(requests)
PY

# One run of the study: "WALL USER SYS" on its last line of $work/NAME.time.
run_plain() {
  /usr/bin/time -f "%e %U %S" -o "$work/$1.time" \
    "$binary" run "$study" --db "$work/$1.sqlite" --threads "$threads" --quiet >"$work/$1.out" 2>"$work/$1.err"
}
run_served() {
  /usr/bin/time -f "%e %U %S" -o "$work/$1.time" \
    "$binary" run "$study" --db "$work/$1.sqlite" --threads "$threads" --quiet --serve 0 >"$work/$1.out" 2>"$work/$1.err" &
  local pid=$! port=""
  for _ in $(seq 600); do
    port=$(grep -o 'http://127\.0\.0\.1:[0-9]*/' "$work/$1.err" 2>/dev/null | head -1 | sed 's/.*:\([0-9]*\)\//\1/') || true
    [[ -n $port ]] && break
    sleep 0.1
  done
  [[ -n $port ]] || { echo "serve-overhead: no URL printed" >&2; cat "$work/$1.err" >&2; exit 2; }
  "$python" "$work/poller.py" "$port" >"$work/$1.requests" &
  local poller=$!
  wait "$pid"
  wait "$poller"
}

echo "$(basename "$study") on $threads thread(s) of $(nproc) core(s); load average before: $(cut -d' ' -f1-3 /proc/loadavg)"
for pair in $(seq "$pairs"); do
  if (( pair % 2 )); then run_plain "plain-$pair"; run_served "served-$pair"
  else run_served "served-$pair"; run_plain "plain-$pair"; fi
  "$root/tools/compare-databases.sh" "$work/plain-$pair.sqlite" "$work/served-$pair.sqlite" >"$work/compare-$pair.txt" ||
    { echo "serve-overhead: pair $pair: the served study's results differ:" >&2; cat "$work/compare-$pair.txt" >&2; exit 1; }
done
echo "load average after: $(cut -d' ' -f1-3 /proc/loadavg)"

"$python" - "$work" "$pairs" "$bar" <<'PY'
import sqlite3, statistics, sys
work, pairs, bar = sys.argv[1], int(sys.argv[2]), float(sys.argv[3])
def measured(name):
    wall, user, system = map(float, open(f"{work}/{name}.time").read().split()[-3:])
    steps = sqlite3.connect(f"{work}/{name}.sqlite").execute("select sum(N * steps) from runs").fetchone()[0]
    return wall, user + system, steps
slowdowns = []
for pair in range(1, pairs + 1):
    plain, served = measured(f"plain-{pair}"), measured(f"served-{pair}")
    requests = int(open(f"{work}/served-{pair}.requests").read() or 0)
    ratio = (served[2] / served[0]) / (plain[2] / plain[0])
    slowdowns.append(1 - ratio)
    print(f"pair {pair}: without --serve {plain[2] / plain[0]:.4g} particle-steps/s ({plain[0]:.1f} s wall, "
          f"{plain[1]:.1f} s CPU); with --serve and {requests} requests {served[2] / served[0]:.4g} "
          f"({served[0]:.1f} s wall, {served[1]:.1f} s CPU): throughput ratio {ratio:.4f}; results identical")
slowdown = statistics.median(slowdowns)
print(f"slowdown with --serve (median of {pairs} pair(s), range {min(slowdowns):+.4f} to {max(slowdowns):+.4f}): "
      f"{slowdown:+.4f}, {'within' if slowdown <= bar else 'ABOVE'} the bar {bar:g}")
sys.exit(0 if slowdown <= bar else 1)
PY
