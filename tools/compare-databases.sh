#!/usr/bin/env bash
# Compares the results of two shearstudy databases row by row: the runs table (every column but the wall-clock
# ones: created, started, finished, wall_packing_s, wall_shearing_s), the results table and the samples table,
# each dumped in full with quote() (reals to the last bit) and ordered by key. Columns are taken in the order of
# their names, so a column that a migration appended compares with the same column of a new store, and a column
# renamed by a migration (checkpoint_interval to checkpoint_interval_s) still with its old self.
# Usage: tools/compare-databases.sh A.sqlite B.sqlite   Exit status: 0 identical, 1 different, 2 bad usage.
set -euo pipefail
[[ $# -eq 2 && -f $1 && -f $2 ]] || { echo "usage: compare-databases.sh A.sqlite B.sqlite" >&2; exit 2; }
command -v sqlite3 >/dev/null || { echo "compare-databases: needs the sqlite3 shell" >&2; exit 2; }
skip="'created','started','finished','wall_packing_s','wall_shearing_s'"
dump() {  # DB TABLE ORDER
  local columns
  columns=$(sqlite3 "$1" "select group_concat('quote(\"' || name || '\")', ' || ''|'' || ') from
                          (select name from pragma_table_info('$2') where name not in ($skip) order by name)")
  sqlite3 "$1" "select $columns from \"$2\" order by $3"
}
status=0
for spec in "runs:id" "results:run_id, quantity" "samples:run_id, sample_index"; do
  table=${spec%%:*}
  order=${spec#*:}
  a=$(dump "$1" "$table" "$order" | sha256sum | cut -c1-16)
  b=$(dump "$2" "$table" "$order" | sha256sum | cut -c1-16)
  rows=$(sqlite3 "$1" "select count(*) from $table")
  if [[ $a == "$b" ]]; then echo "$table: identical ($rows rows, sha256 $a)"
  else echo "$table: DIFFERENT ($a vs $b)"; status=1; fi
done
exit $status
