#!/usr/bin/env bash
# Study throughput: runs studies/quick.json on every core into a fresh temporary database and prints the parallel
# efficiency of the run (sum of the runs' times / (study wall time x threads)) as the run's summary reports it, and
# the same ratio to three digits from the runs' timestamps, with the machine's load before and after (another job
# on the same cores lowers the efficiency: say under what load a figure was taken). Exit status 1 below the bar.
#
#   bash tools/study-throughput.sh [--threads N] [--bar 0.9] [--study studies/quick.json]
# Environment: SHEARSTUDY (default build/shearstudy).
set -euo pipefail

root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
binary=${SHEARSTUDY:-$root/build/shearstudy}
# Debian's python3, which has what tools/setup.sh installs; the first python3 on PATH may be another (pyenv).
python=/usr/bin/python3; [[ -x $python ]] || python=python3
study=$root/studies/quick.json
threads=$(nproc)
bar=0.9
while [[ $# -gt 0 ]]; do
  case $1 in
    --threads) threads=$2; shift 2 ;;
    --bar) bar=$2; shift 2 ;;
    --study) study=$2; shift 2 ;;
    *) echo "usage: $0 [--threads N] [--bar 0.9] [--study FILE]" >&2; exit 2 ;;
  esac
done
[[ -x $binary ]] || { echo "study-throughput: no $binary (build first, or set SHEARSTUDY)" >&2; exit 2; }

work=$(mktemp -d "${TMPDIR:-/tmp}/shearstudy-throughput.XXXXXX")
trap 'rm -rf "$work"' EXIT

echo "$(basename "$study") on $threads thread(s) of $(nproc) core(s), $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | sed 's/^ //')"
echo "load average before: $(cut -d' ' -f1-3 /proc/loadavg)"
"$binary" run "$study" --db "$work/throughput.sqlite" --threads "$threads" --quiet | tee "$work/summary.txt"
echo "load average after: $(cut -d' ' -f1-3 /proc/loadavg)"

# The summary ("wall time 2m05s on 2 threads, run time 4m03s, parallel efficiency 97%") rounds to 1%. The runs'
# timestamps give the same ratio to the millisecond: started when a run's job began, finished when its result was
# stored, so the sum of finished - started over the span max(finished) - min(started), times the threads; that span
# leaves out the command's start-up before the first run, which the summary's wall time counts. The bar is judged on
# the summary's figure, the conservative one.
line=$(grep 'parallel efficiency' "$work/summary.txt") || { echo "study-throughput: no efficiency in the summary" >&2; exit 2; }
"$python" - "$line" "$threads" "$bar" "$work/throughput.sqlite" <<'PYTHON'
import re, sqlite3, sys
line, threads, bar, db = sys.argv[1], int(sys.argv[2]), float(sys.argv[3]), sys.argv[4]
reported = int(re.search(r"parallel efficiency (\d+)%", line).group(1))
seconds = "(julianday({}) - julianday({})) * 86400.0"
runs, busy, span = sqlite3.connect(db).execute(
    f"select count(*), sum({seconds.format('finished', 'started')}), "
    f"{seconds.format('max(finished)', 'min(started)')} from runs where status in ('done', 'not_converged')"
).fetchone()
efficiency = busy / (span * threads) if span else float("nan")
print(f"{runs} runs, {busy:.1f} s of run time in {span:.1f} s from the first start to the last result on {threads} "
      f"threads: {efficiency:.3f}")
passed = reported / 100 >= bar
print(f"parallel efficiency {reported / 100:.2f} (the run summary's), which {'meets' if passed else 'is BELOW'} the "
      f"bar {bar:g}")
sys.exit(0 if passed else 1)
PYTHON
