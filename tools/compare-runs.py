#!/usr/bin/python3
"""Compares the finished runs of database A with the runs of the same spec in database B, bit for bit.

Usage: tools/compare-runs.py A.sqlite B.sqlite
For every run of A that is done or not_converged, the run of B with the same canonical spec: its runs row (every
column both databases have, but ids and wall-clock columns), its results rows and its samples rows (reals compared
by quote(), to the last bit). Columns and quantities that only one database has are listed with the values A's
matched runs hold there, so that a column added since B was made can be seen to hold its neutral value.
Unlike tools/compare-databases.sh it compares runs by what they are, not by position or id, so A may hold
a subset of B's runs. Exit status: 0 all matched runs identical, 1 a difference or an unmatched run, 2 bad usage.
"""

import sqlite3
import sys

SKIP = {"id", "study_id", "run_id", "created", "started", "finished", "wall_packing_s", "wall_shearing_s"}


def columns(db, table):
    return [row[1] for row in db.execute(f"pragma table_info('{table}')")]


def main():
    if len(sys.argv) != 3:
        print(__doc__.strip().splitlines()[2], file=sys.stderr)
        return 2
    a = sqlite3.connect(f"file:{sys.argv[1]}?mode=ro", uri=True)
    a.execute("attach ? as b", (f"file:{sys.argv[2]}?mode=ro",))
    status = 0
    only = {}
    shared = {}
    for table in ("runs", "results", "samples"):
        ca = columns(a, table)
        cb = [row[1] for row in a.execute(f"pragma b.table_info('{table}')")]
        shared[table] = [c for c in ca if c in cb and c not in SKIP]
        only[table] = ([c for c in ca if c not in cb], [c for c in cb if c not in ca])
    pairs = a.execute("select m.id, o.id from main.runs m left join b.runs o on o.spec = m.spec "
                      "where m.status in ('done', 'not_converged') order by m.id").fetchall()
    quantities_a = {q for (q,) in a.execute("select distinct quantity from main.results")}
    quantities_b = {q for (q,) in a.execute("select distinct quantity from b.results")}
    common = sorted(quantities_a & quantities_b)
    identical = 0
    for mine, other in pairs:
        if other is None:
            print(f"run {mine}: no run of the same spec in B")
            status = 1
            continue
        same = True
        for table, key, order in (("runs", "id", ""), ("results", "run_id", " and quantity in (%s) order by quantity"
                                                      % ",".join("?" * len(common))),
                                  ("samples", "run_id", " order by sample_index")):
            cols = " || '|' || ".join(f'quote("{c}")' for c in shared[table])
            args = common if table == "results" else []
            rows_a = a.execute(f"select {cols} from main.{table} where {key} = ?" + order, [mine, *args]).fetchall()
            rows_b = a.execute(f"select {cols} from b.{table} where {key} = ?" + order, [other, *args]).fetchall()
            if rows_a != rows_b:
                print(f"run {mine} (B's run {other}): {table} DIFFERENT")
                same = False
        identical += same
        status |= 0 if same else 1
    print(f"{identical} of {len(pairs)} finished runs of A identical to B's runs of the same spec "
          f"(runs: {len(shared['runs'])} columns, results: {len(common)} quantities, samples: "
          f"{len(shared['samples'])} columns)")
    ids = ",".join(str(m) for m, o in pairs if o is not None) or "null"
    for table, (in_a, in_b) in only.items():
        for c in in_a:
            where = "id" if table == "runs" else "run_id"
            lo, hi, nulls = a.execute(f'select min("{c}"), max("{c}"), sum("{c}" is null) from main.{table} '
                                      f"where {where} in ({ids})").fetchone()
            print(f"only in A: {table}.{c}, over the matched runs from {lo} to {hi} ({nulls or 0} NULL)")
        for c in in_b:
            print(f"only in B: {table}.{c}")
    for q in sorted(quantities_a - quantities_b):
        lo, hi = a.execute(f"select min(mean), max(mean) from main.results where quantity = ? and run_id in ({ids})",
                           (q,)).fetchone()
        print(f"only in A: results for {q}, mean over the matched runs from {lo} to {hi}")
    for q in sorted(quantities_b - quantities_a):
        print(f"only in B: results for {q}")
    return status


if __name__ == "__main__":
    sys.exit(main())
