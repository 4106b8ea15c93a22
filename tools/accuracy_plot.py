#!/usr/bin/python3
"""The cost-accuracy figure: for each state (a row) and numerical setting (a column), every setting's deviation from
the most accurate one, in % with its combined error bar, against the wall time it took (or, with --cost
particle-steps, the work it needed, which does not depend on the machine's load), one marker per quantity, with the
2% and 0.5% bands. Reads the JSON of `shearstudy analyze accuracy --json` (a file or standard input):

    build/shearstudy analyze accuracy --db results.sqlite --json | tools/accuracy_plot.py --out accuracy.png

Needs matplotlib (Debian: python3-matplotlib). One PNG per study: OUT itself for a single study, OUT with the
study's name before the suffix otherwise.
"""

import argparse
import json
import math
import os
import sys

from needs import need

need("matplotlib", "python3-matplotlib").use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter  # noqa: E402

MARKERS = {"P": "o", "sigma_xy": "s", "sigma_yy": "^", "Gamma": "D"}
LABELS = {"P": "P*", "sigma_xy": "σxy*", "sigma_yy": "σyy*", "Gamma": "Γ*"}


def compact(x):
    """1e4 rather than 10000."""
    exponent = round(math.log10(x)) if x > 0 else 0
    return f"1e{exponent}" if x > 0 and exponent >= 3 and x == 10.0 ** exponent else f"{x:g}"


def state_label(state):
    return f"C = {state['C']:g}, K* = {compact(state['kstar'])}, e = {state['restitution']:g}, μ = {state['mu']:g}"


COSTS = {"wall": ("wall_s", "wall time, s"), "particle-steps": ("particle_steps", "particle-steps (N x steps)")}


def plot_study(study, quantities, tolerances, out, cost):
    field, cost_label = COSTS[cost]
    families = [f for f in study["families"] if f["series"]]
    if not families:
        return False
    settings = []
    for f in families:
        for s in f["series"]:
            if s["setting"] not in settings:
                settings.append(s["setting"])
    fig, axes = plt.subplots(len(families), len(settings), figsize=(4.2 * len(settings), 3.4 * len(families)),
                             squeeze=False)
    for r, family in enumerate(families):
        for c, setting in enumerate(settings):
            ax = axes[r][c]
            series = next((s for s in family["series"] if s["setting"] == setting), None)
            if series is None:
                ax.set_visible(False)
                continue
            for tolerance, shade in zip(sorted(tolerances, reverse=True), ("0.92", "0.82")):
                ax.axhspan(-100 * tolerance, 100 * tolerance, color=shade, zorder=0)
            rows = [row for row in series["rows"] if row[field]]
            if not rows:
                continue
            # Quantities side by side around each time, so that their error bars do not hide each other: a shift of
            # a fixed share of the axis's decades.
            walls = [row[field] for row in rows]
            decades = max(math.log10(max(walls) / min(walls)), 0.3)
            for k, q in enumerate(quantities):
                xs, ys, es = [], [], []
                for row in rows:
                    d = row["quantities"][q]
                    if d["relative"] is None:
                        continue
                    xs.append(row[field] * 10 ** (0.012 * decades * (k - (len(quantities) - 1) / 2)))
                    ys.append(100 * d["relative"])
                    es.append(100 * (d["relative_err"] or 0.0))
                ax.errorbar(xs, ys, yerr=es, fmt=MARKERS.get(q, "o"), ms=4, capsize=2, label=LABELS.get(q, q))
            for row in rows:
                label = f"{row['value']:g}" + (" (ref)" if row["reference"] else "")
                if row["not_converged"]:
                    label += "*"
                ax.annotate(label, (row[field], 0), textcoords="offset points", xytext=(0, -14), ha="center",
                            fontsize=7)
            # Log time axis when the times span a decade or so; a narrow span reads better (and labels cleanly)
            # on a linear one.
            span = math.log10(max(walls) / min(walls))
            if span > 0.5 or span < 0.02:
                ax.set_xscale("log")
                if span < 0.02:  # every setting cost the same (runs that all stopped at the same strain)
                    ax.set_xlim(min(walls) / 2, max(walls) * 2)
                ax.xaxis.set_major_locator(LogLocator(base=10, subs=(1.0, 2.0, 5.0)))
                ax.xaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:.3g}"))
                ax.xaxis.set_minor_formatter(NullFormatter())
            ax.axhline(0, color="k", lw=0.5)
            ax.set_xlabel(cost_label)
            ax.set_ylabel("deviation, %")
            ax.set_title(f"{setting}: {state_label(family['state'])}", fontsize=8)
            recs = [f"{100 * rec['tolerance']:g}%: {rec['value']:g}" if rec["value"] is not None
                    else f"{100 * rec['tolerance']:g}%: -" for rec in series["recommendations"]]
            ax.text(0.02, 0.97, "recommended " + ", ".join(recs), transform=ax.transAxes, fontsize=7, va="top")
            if r == 0 and c == 0:
                ax.legend(fontsize=7, loc="lower right")
    fig.suptitle(f"{study['study']}: what accuracy costs (bands: ±{', ±'.join(f'{100 * t:g}%' for t in tolerances)})",
                 fontsize=10)
    fig.tight_layout()
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return True


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("json", nargs="?", default="-", help="analyze accuracy --json output (default: stdin)")
    parser.add_argument("--out", default="accuracy.png")
    parser.add_argument("--cost", choices=sorted(COSTS), default="wall",
                        help="the x axis: wall time (default) or particle-steps")
    args = parser.parse_args()
    document = json.load(sys.stdin if args.json == "-" else open(args.json))
    studies = document["studies"]
    written = 0
    for study in studies:
        out = args.out
        if len(studies) > 1:
            stem, ext = os.path.splitext(args.out)
            out = f"{stem}_{study['study']}{ext or '.png'}"
        if plot_study(study, document["quantities"], document["tolerances"], out, args.cost):
            print(out)
            written += 1
    if written == 0:
        print("accuracy_plot: no state with a numerical setting varied", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
