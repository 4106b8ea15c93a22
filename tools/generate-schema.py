#!/usr/bin/python3
"""Writes the GENERATED block of schemas/results.sql: the samples table and the summary views.

Usage: tools/generate-schema.py [--shearstudy BIN] [--check] [SCHEMA]
The quantity columns come from sim/quantities.h (its X(name, ...) lines), the parameter columns from the
parameter table as the binary prints it (`shearstudy parameters --json`). With --check nothing is written:
exit 1 if SCHEMA (default schemas/results.sql) is not what this script would write, 0 if it is.
"""

import argparse
import json
import pathlib
import re
import subprocess
import sys

ROOT = pathlib.Path(__file__).resolve().parent.parent
BEGIN, END = "-- BEGIN GENERATED\n", "-- END GENERATED\n"


def generated_block(names, point, params):
    outcome = ["status", "error", "N", "steps", "total_strain", "steady_state_start_strain",
               "wall_packing_s", "wall_shearing_s", "energy_balance", "energy_balance_err", "started",
               "finished"]
    def pivot(mean, err, source, ci95=None):
        columns = ((mean, ""), (err, "_err")) + (((ci95, "_ci95"),) if ci95 else ())
        return [f"  max(case when {source}quantity = '{q}' then {source}{col} end) as {q}{suffix}"
                for q in names for col, suffix in columns]
    def lines(items, indent="  ", width=110):
        rows = [indent + items[0]]
        for item in items[1:]:
            if len(rows[-1]) + len(item) + 3 > width: rows[-1] += ","; rows.append(indent + item)
            else: rows[-1] += ", " + item
        return "\n".join(rows)
    out = ["create table if not exists samples (",
           "  run_id       integer not null references runs(id) on delete cascade,",
           "  sample_index integer not null check (sample_index >= 0),  -- 0-based position in the downsampled series",
           "  strain       real not null check (strain >= 0),"]
    out += [f"  {q} real," for q in names]
    out += ["  primary key (run_id, sample_index)", ") strict, without rowid;", "",
            "drop view if exists summary;", "create view summary as", "select",
            "  r.id as run_id, r.study_id as study_id, s.name as study,"]
    out += [lines([f"r.{c} as {c}" for c in params + outcome]) + ","]
    out += [",\n".join(pivot("mean", "stderr", "q."))]
    out += ["from runs r", "join studies s on s.id = r.study_id",
            "left join results q on q.run_id = r.id", "group by r.id;", "",
            "drop view if exists summary_replicas;", "create view summary_replicas as",
            "with finished as (", "  select", "    r.study_id as study_id, r.status as status,"]
    out += [lines([f"r.{c} as {c}" for c in point], "    ") + ","]
    out += ["    q.quantity as quantity, q.mean as run_mean, q.stderr as run_stderr,",
            "    avg(q.mean) over point as point_mean, count(q.mean) over point as n",
            "  from runs r join results q on q.run_id = r.id",
            "  where r.status in ('done', 'not_converged')", "  window point as (partition by r.study_id,"]
    out += [lines([f"r.{c}" for c in point], "    ") + ", q.quantity)", "),", "combined as (", "  select study_id,"]
    out += [lines(point, "    ") + ", quantity,"]
    out += ["    count(*) as replicas, sum(status = 'not_converged') as not_converged, max(n) as n,",
            "    max(point_mean) as mean,",
            "    case when max(n) >= 2",
            "      then sqrt(sum((run_mean - point_mean) * (run_mean - point_mean)) / (max(n) - 1)) end as spread,",
            "    max(case when run_mean is not null then run_stderr end) as single_stderr,",
            "    case when count(case when run_mean is not null and run_stderr is null then 1 end) = 0",
            "      then sqrt(sum(case when run_mean is not null then run_stderr * run_stderr end)) / max(n) end",
            "      as within_stderr",
            "  from finished", "  group by study_id,"]
    out += [lines(point, "    ") + ", quantity", "),", "estimates as (",
            "  select c.*,",
            "    case when c.n >= 2",
            "      then max(c.spread / sqrt(c.n), coalesce(c.within_stderr, 0.0))",
            "      else c.single_stderr end as err,",
            "    (select t975 from t_quantiles t where t.dof >= (case when c.n >= 2 then c.n - 1 else 1000000000 end)",
            "     order by t.dof limit 1) as t975",
            "  from combined c", "),", "intervals as (",
            "  select e.*, e.t975 * e.err as ci95 from estimates e", ")", "select",
            "  p.study_id as study_id, (select name from studies where id = p.study_id) as study,"]
    out += [lines([f"p.{c} as {c}" for c in point]) + ","]
    out += ["  max(p.replicas) as replicas, max(p.not_converged) as not_converged,"]
    out += [",\n".join(pivot("mean", "err", "p.", "ci95"))]
    out += ["from intervals p", "group by p.study_id,"]
    out += [lines([f"p.{c}" for c in point]) + ";"]
    return "\n".join(out) + "\n"


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--shearstudy", default=str(ROOT / "build" / "shearstudy"), help="the shearstudy binary")
    parser.add_argument("--check", action="store_true", help="only check that SCHEMA is up to date")
    parser.add_argument("schema", nargs="?", default=str(ROOT / "schemas" / "results.sql"))
    args = parser.parse_args()

    header = (ROOT / "sim" / "quantities.h").read_text()
    names = re.findall(r"^\s*X\((\w+),", header, re.M)
    table = json.loads(subprocess.run([args.shearstudy, "parameters", "--json"], check=True,
                                      capture_output=True, text=True).stdout)
    columns = [(column, p["role"]) for p in table for column in p["columns"]]
    point = [c for c, role in columns if role == "point"]
    params = [c for c, role in columns if role in ("point", "replica")]

    text = pathlib.Path(args.schema).read_text()
    head, rest = text.split(BEGIN)
    tail = rest.split(END)[1]
    new_text = head + BEGIN + generated_block(names, point, params) + END + tail
    if args.check:
        if new_text != text:
            print(f"{args.schema}: the GENERATED block is out of date; run tools/generate-schema.py", file=sys.stderr)
            return 1
        return 0
    pathlib.Path(args.schema).write_text(new_text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
