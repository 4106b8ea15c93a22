#!/usr/bin/env bash
# Kill -9 a study at seeded random moments, restarting it each time, then check that nothing was lost or
# changed: PRAGMA integrity_check is ok, every run is stored exactly once with all its results, and the results
# equal those of an uninterrupted run of the same study bit for bit.
#
# Usage: tools/kill-test.sh [STUDY.json] [KILLS] [SEED]
#   STUDY  default: a small variant of studies/quick.json (its C x K* grid in a 5 D box to strain 4, with a
#          checkpoint every 0.2 s so that restarts resume mid-run); a few minutes in all on 2 cores
#   KILLS  kills that must hit a running process (default 10); SEED seeds the kill moments (default 1)
# Environment: SHEARSTUDY (the binary, default build/shearstudy), THREADS (default 2), KEEP=1 keeps the work
# directory. Needs the sqlite3 command-line shell and python3. Exit status 0 if every check passed.
set -euo pipefail

here=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
study=${1:-}
kills=${2:-10}
seed=${3:-1}
bin=${SHEARSTUDY:-$here/build/shearstudy}
threads=${THREADS:-2}

for tool in sqlite3 python3; do
  command -v "$tool" >/dev/null || { echo "kill-test: needs $tool" >&2; exit 2; }
done
[[ -x $bin ]] || { echo "kill-test: no shearstudy binary at $bin (set SHEARSTUDY)" >&2; exit 2; }
[[ $kills =~ ^[0-9]+$ && $seed =~ ^[0-9]+$ ]] || { echo "kill-test: KILLS and SEED must be whole numbers" >&2; exit 2; }

work=$(mktemp -d "${TMPDIR:-/tmp}/shearstudy-kill-test.XXXXXX")
child=""
cleanup() {
  if [[ -n $child ]] && kill -0 "$child" 2>/dev/null; then kill -9 "$child" 2>/dev/null || true; fi
  if [[ ${KEEP:-0} == 1 ]]; then echo "kill-test: work directory kept: $work"; else rm -rf "$work"; fi
}
trap cleanup EXIT

if [[ -z $study ]]; then
  study=$work/quick-small.json
  python3 - "$here/studies/quick.json" "$study" <<'EOF'
import json, sys
quick = json.load(open(sys.argv[1]))
quick.pop("$schema", None)
quick["name"] = "quick-small"
quick["description"] = "tools/kill-test.sh: the grid of studies/quick.json in a small box to a small strain"
quick["base"].update({"box": 5, "max_strain": 4, "min_strain": 2, "check_interval": 0.5, "min_samples": 5,
                      "checkpoint_interval_s": 0.2})
json.dump(quick, open(sys.argv[2], "w"), indent=2)
EOF
fi
[[ -f $study ]] || { echo "kill-test: no study file $study" >&2; exit 2; }

now_ms() { date +%s%3N; }
q() { sqlite3 -readonly "$1" "$2"; }

# The uninterrupted reference, which also times the study.
start=$(now_ms)
set +e
"$bin" run "$study" --db "$work/reference.sqlite" --threads "$threads" >"$work/reference.log" 2>&1
reference_status=$?
set -e
reference_ms=$(( $(now_ms) - start ))
if (( reference_status != 0 && reference_status != 1 )); then
  echo "kill-test: the reference run exited with $reference_status; see $work/reference.log" >&2
  KEEP=1
  exit 1
fi

# Kill moments uniform in [10 ms, reference time / (2 KILLS)]: about a quarter of the study is done when the
# kills end, so that every kill lands on a running process, at any phase (start-up, mid-run, checkpoint,
# commit), even when the machine runs the restarts faster than it ran the timed reference (a shared machine's
# load changes by a factor 2 within a minute).
RANDOM=$seed
window_ms=$(( reference_ms / (2 * (kills > 0 ? kills : 1)) ))
(( window_ms > 20 )) || window_ms=20
landed=0 missed=0 with_checkpoints=0 attempts=0
db=$work/killed.sqlite
while (( landed < kills && attempts < 3 * kills + 10 )); do
  attempts=$(( attempts + 1 ))
  if [[ -f $db ]] && (( $(q "$db" 'select count(*) from checkpoints' 2>/dev/null || echo 0) > 0 )); then
    with_checkpoints=$(( with_checkpoints + 1 ))
  fi
  delay_ms=$(( 10 + (RANDOM * 32768 + RANDOM) % (window_ms - 9) ))
  "$bin" run "$study" --db "$db" --threads "$threads" >>"$work/killed.log" 2>&1 &
  child=$!
  sleep "$(printf '%d.%03d' $(( delay_ms / 1000 )) $(( delay_ms % 1000 )))"
  if kill -9 "$child" 2>/dev/null; then
    wait "$child" 2>/dev/null || true
    landed=$(( landed + 1 ))
    echo "kill $landed after $delay_ms ms" >>"$work/killed.log"
  else
    wait "$child" 2>/dev/null || true
    missed=$(( missed + 1 ))
    break  # the study finished before the kill: nothing is left to interrupt
  fi
  child=""
done

# The last restart runs to the end; then one more must find nothing to run.
set +e
"$bin" run "$study" --db "$db" --threads "$threads" >>"$work/killed.log" 2>&1
final_status=$?
"$bin" run "$study" --db "$db" --threads "$threads" >"$work/rerun.log" 2>&1
set -e

failures=()
check() {  # check DESCRIPTION EXPECTED ACTUAL
  if [[ $2 == "$3" ]]; then echo "  ok    $1"; else echo "  FAIL  $1: expected $2, got $3"; failures+=("$1"); fi
}

# Exact dumps: quote() prints every real to its last bit. Wall times and timestamps are left out.
dump() {
  local file=$1
  q "$file" "select id, spec, status, N, steps, quote(total_strain), quote(steady_state_start_strain),
                    quote(energy_balance), quote(energy_balance_err), error from runs order by id"
  q "$file" "select run_id, quantity, quote(mean), quote(stderr), quote(n_eff), quote(stddev) from results
             order by run_id, quantity"
  local columns
  columns=$(q "$file" "select group_concat('quote(' || name || ')', ', ') from pragma_table_info('samples')") ||
    columns="'no samples table'"
  q "$file" "select $columns from samples order by run_id, sample_index"
}
dump "$work/reference.sqlite" >"$work/reference.dump"
dump "$db" >"$work/killed.dump"

runs=$(q "$work/reference.sqlite" 'select count(*) from runs')
recovered=$(grep -c 'left running by a process' "$work/killed.log" || true)
finished="('done', 'not_converged')"
echo "kill-test: $(basename "$study"), $runs runs on $threads threads; uninterrupted: $reference_ms ms"
first=""
(( missed == 0 )) || first=", then the study finished first"
echo "  $landed kills landed (seed $seed, moments in [10, $window_ms] ms)$first"
echo "  $with_checkpoints restarts found checkpoints to resume from; $recovered recovered runs a kill left running"
check "kills that hit a running process" "$kills" "$landed"
check "exit status of the last restart (the reference's)" "$reference_status" "$final_status"
check "a rerun finds nothing to run" 1 "$(grep -c 'nothing to run' "$work/rerun.log" || true)"
check "PRAGMA integrity_check" ok "$(q "$db" 'pragma integrity_check')"
check "runs stored" "$runs" "$(q "$db" 'select count(*) from runs')"
check "runs stored more than once" 0 \
  "$(q "$db" 'select count(*) from (select 1 from runs group by study_id, spec having count(*) > 1)')"
check "runs not finished" 0 \
  "$(q "$db" "select count(*) from runs where status not in $finished and status <> 'failed'")"
check "finished runs without every result" 0 \
  "$(q "$db" "select count(*) from runs r where status in $finished and (select count(*) from results q
              where q.run_id = r.id) <> (select count(*) from quantities)")"
check "checkpoints left" 0 "$(q "$db" 'select count(*) from checkpoints')"
check "rows that differ from the uninterrupted run (runs, results, samples)" 0 \
  "$(diff "$work/reference.dump" "$work/killed.dump" | grep -c '^[<>]' || true)"
check "rows compared" "$(wc -l <"$work/reference.dump")" "$(wc -l <"$work/killed.dump")"

if (( ${#failures[@]} )); then
  KEEP=1
  echo "kill-test: FAILED (${#failures[@]} checks)"
  exit 1
fi
echo "kill-test: passed"
