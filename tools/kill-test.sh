#!/usr/bin/env bash
# Kill -9 a study at seeded random moments, restarting it each time, then check that nothing was lost or
# changed: PRAGMA integrity_check is ok, every run is stored exactly once with all its results, and the results
# equal those of an uninterrupted run of the same study bit for bit. Each restart is killed only after it has
# written a checkpoint, so that the next one resumes runs mid-run: the test fails when no restart did.
#
# Usage: tools/kill-test.sh [STUDY.json] [KILLS] [SEED]
#   STUDY  default: a small variant of studies/quick.json (its C x K* grid in a 5 D box to strain 4, with a
#          checkpoint every 0.2 s); under a minute in all on 2 cores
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

# Debian's python3, which has what tools/setup.sh installs; the first python3 on PATH may be another (pyenv).
python=/usr/bin/python3; [[ -x $python ]] || python=python3
for tool in sqlite3 "$python"; do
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
  "$python" - "$here/studies/quick.json" "$study" <<'EOF'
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

# Kill moments. A restart is killed only once it has written a checkpoint (a checkpoints row updated since it
# started), then after a delay uniform in [0, 2 checkpoint intervals] drawn from SEED: the kill lands mid-run, in
# a checkpoint's write, a finished run's commit or another run's start, and the next restart finds checkpoints of
# runs left running and resumes them. Each restart that found such checkpoints counts as a resumption; the test
# fails without one. A checkpoint's strain must never go back across a restart (a run started again from its
# packing would, unless it got past its old checkpoint before the next kill).
RANDOM=$seed
interval_ms=$(q "$work/reference.sqlite" 'select cast(round(max(checkpoint_interval_s) * 1000) as integer) from runs')
(( interval_ms > 0 )) || interval_ms=1
now_utc() { sqlite3 :memory: "select strftime('%Y-%m-%dT%H:%M:%fZ', 'now')"; }  # the clock the store stamps with
db=$work/killed.sqlite
checkpoints_of_left_runs() {  # "run_id strain" per line for runs a killed process left running
  [[ -f $db ]] || return 0
  q "$db" "select c.run_id || ' ' || quote(c.strain) from checkpoints c join runs r on r.id = c.run_id
           where r.status in ('running', 'interrupted') order by c.run_id"
}
landed=0 missed=0 resumed=0 runs_resumed=0 went_back=0 attempts=0
while (( landed < kills && attempts < 3 * kills + 10 )); do
  attempts=$(( attempts + 1 ))
  left=$(checkpoints_of_left_runs)
  started=$(now_utc)
  start=$(now_ms)
  "$bin" run "$study" --db "$db" --threads "$threads" >>"$work/killed.log" 2>&1 &
  child=$!
  until ! kill -0 "$child" 2>/dev/null ||
        (( $(q "$db" "select count(*) from checkpoints where updated > '$started'" 2>/dev/null || echo 0) > 0 )); do
    sleep 0.01
  done
  checkpointed_ms=$(( $(now_ms) - start ))
  delay_ms=$(( (RANDOM * 32768 + RANDOM) % (2 * interval_ms + 1) ))
  kill_at=$(( $(now_ms) + delay_ms ))
  while kill -0 "$child" 2>/dev/null && (( $(now_ms) < kill_at )); do
    left_ms=$(( kill_at - $(now_ms) ))
    (( left_ms < 50 )) || left_ms=50
    (( left_ms > 0 )) && sleep "0.$(printf '%03d' "$left_ms")"
  done
  if kill -9 "$child" 2>/dev/null; then
    wait "$child" 2>/dev/null || true
    landed=$(( landed + 1 ))
    echo "kill $landed: first checkpoint after $checkpointed_ms ms, killed $delay_ms ms later" >>"$work/killed.log"
  else
    wait "$child" 2>/dev/null || true
    missed=$(( missed + 1 ))
    break  # the study finished before the kill: nothing is left to interrupt
  fi
  child=""
  if [[ -n $left ]]; then
    resumed=$(( resumed + 1 ))
    runs_resumed=$(( runs_resumed + $(wc -l <<<"$left") ))
    while read -r run strain; do
      now=$(q "$db" "select quote(strain) from checkpoints where run_id = $run")
      if [[ -n $now ]] && awk -v now="$now" -v before="$strain" 'BEGIN { exit !(now + 0 < before + 0) }'; then
        went_back=$(( went_back + 1 ))
        echo "run $run: checkpoint at strain $strain before the restart, $now after it" >>"$work/killed.log"
      fi
    done <<<"$left"
  fi
done

# The last restart runs to the end; then one more must find nothing to run.
left=$(checkpoints_of_left_runs)
if [[ -n $left ]]; then
  resumed=$(( resumed + 1 ))
  runs_resumed=$(( runs_resumed + $(wc -l <<<"$left") ))
fi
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
recovered=$(sed -nE 's/.* ([0-9]+) run\(s\) left running by a process.*/\1/p' "$work/killed.log" | awk '{ n += $1 } END { print n + 0 }')
finished="('done', 'not_converged')"
echo "kill-test: $(basename "$study"), $runs runs on $threads threads; uninterrupted: $reference_ms ms"
first=""
(( missed == 0 )) || first=", then the study finished first"
echo "  $landed kills landed (seed $seed), each $(( 2 * interval_ms )) ms at most after the restart's first checkpoint"
echo "  $resumed restarts resumed $runs_resumed runs from their checkpoints; the restarts recovered $recovered runs a kill left running"
check "kills that hit a running process" "$kills" "$landed"
check "a restart resumed runs from their checkpoints" yes "$( (( resumed > 0 || kills == 0 )) && echo yes || echo no)"
check "checkpoints that went back across a restart" 0 "$went_back"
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
