#!/bin/bash
# Times two shearstudy binaries against each other on one `simulate` run, in interleaved pairs (A B, B A, A B,
# ...), pinned to one core: per pair the ratio B / A of the shearing wall time that `simulate --json` reports,
# then the median and range of the ratios and of each binary's particle-steps per second. Unlike ab-kernels.sh it
# needs no shared checkpoint format, so it compares builds whose states differ.
#
#   bench/ab-binaries.sh [--pairs N] [--cpu K] A B [simulate options...]
#
# The default simulate options are the reference state: --C 0.6 --kstar 1e4 --e 0.7 --mu 0.5 --strain 5.
set -euo pipefail
pairs=8
cpu=1
while [[ $# -gt 0 && $1 == --* ]]; do
  case "$1" in
    --pairs) pairs=$2; shift 2 ;;
    --cpu) cpu=$2; shift 2 ;;
    *) echo "ab-binaries.sh: unknown option $1" >&2; exit 2 ;;
  esac
done
if [[ $# -lt 2 ]]; then
  echo "usage: bench/ab-binaries.sh [--pairs N] [--cpu K] A B [simulate options...]" >&2
  exit 2
fi
a=$1 b=$2
shift 2
options=("$@")
[[ ${#options[@]} -gt 0 ]] || options=(--C 0.6 --kstar 1e4 --e 0.7 --mu 0.5 --strain 5)
pin=()
command -v taskset >/dev/null && pin=(taskset -c "$cpu")
run() {  # BINARY -> "shearing_seconds particle_steps_per_second"
  "${pin[@]}" "$1" simulate "${options[@]}" --json |
    python3 -c 'import json, sys; j = json.load(sys.stdin); s = j["wall_s"]["shearing"]
print(s, j["N"] * j["steps"] / s)'
}
ratios=() rate_a=() rate_b=()
for ((k = 0; k < pairs; ++k)); do
  if ((k % 2 == 0)); then read -r ta ra < <(run "$a"); read -r tb rb < <(run "$b")
  else read -r tb rb < <(run "$b"); read -r ta ra < <(run "$a"); fi
  ratios+=("$(python3 -c "print($tb / $ta)")") rate_a+=("$ra") rate_b+=("$rb")
  echo "pair $((k + 1)): A $ta s, B $tb s, B/A ${ratios[-1]}"
done
python3 - "${ratios[*]}" "${rate_a[*]}" "${rate_b[*]}" <<'PY'
import statistics, sys
ratios, a, b = ([float(x) for x in arg.split()] for arg in sys.argv[1:])
print(f"B/A shearing time: median {statistics.median(ratios):.4f}, range {min(ratios):.4f} to {max(ratios):.4f} "
      f"({len(ratios)} pairs)")
print(f"particle-steps/s: A median {statistics.median(a):.4g} (range {min(a):.4g} to {max(a):.4g}), "
      f"B median {statistics.median(b):.4g} (range {min(b):.4g} to {max(b):.4g})")
PY
