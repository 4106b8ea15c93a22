#!/usr/bin/python3
"""The strong-force network of a shearstudy snapshot, projected on the x-y plane (the paper's Fig. 2), as PNG.

    tools/force_network.py --contacts S_0_contacts.vtp [--particles S_0_particles.vtp] --out S_0.png

Reads the VTK XML PolyData files that `shearstudy snapshot` writes (engine/cli/snapshot.cpp). Contacts whose normal
force exceeds the mean normal force of all contacts are drawn as lines of width proportional to the force and
coloured by it; particles as faint circles. A contact drawn across the Lees-Edwards or a periodic boundary is
drawn twice, from each of its particles to the image of the other, so both halves show inside the box.
Needs matplotlib (Debian: python3-matplotlib).
"""

import argparse
import math
import sys
import xml.etree.ElementTree as ET

from needs import need


def read_polydata(path):
    """Points, point data, cell data and field data of an ASCII VTK XML PolyData file, as lists of floats."""
    root = ET.parse(path).getroot()
    if root.get("type") != "PolyData":
        raise ValueError(f"{path}: not a VTK PolyData file")

    def values(array):
        if array.get("format", "ascii") != "ascii":
            raise ValueError(f"{path}: only ASCII data arrays are read")
        numbers = [float(v) for v in (array.text or "").split()]
        components = int(array.get("NumberOfComponents", "1"))
        if components == 1:
            return numbers
        return [numbers[k:k + components] for k in range(0, len(numbers), components)]

    def named(parent):
        return {a.get("Name"): values(a) for a in parent.findall("DataArray")} if parent is not None else {}

    piece = root.find("PolyData/Piece")
    points = values(piece.find("Points/DataArray"))
    return {"points": points, "point_data": named(piece.find("PointData")),
            "cell_data": named(piece.find("CellData")), "field_data": named(root.find("PolyData/FieldData"))}


def image_shift(point, a, b, offset):
    """The shift (dx, dy) that brings a point just outside the box back in across the sheared images."""
    x, y = point[0], point[1]
    dx = dy = 0.0
    if y >= b:
        dx, dy = -offset, -b
    elif y < 0.0:
        dx, dy = offset, b
    dx -= a * math.floor((x + dx) / a)
    return dx, dy


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--contacts", required=True, help="the snapshot's _contacts.vtp")
    parser.add_argument("--particles", help="the snapshot's _particles.vtp (drawn as faint circles)")
    parser.add_argument("--out", required=True, help="PNG to write")
    parser.add_argument("--dpi", type=int, default=150)
    args = parser.parse_args(argv)

    need("matplotlib", "python3-matplotlib").use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.collections import LineCollection, PatchCollection
    from matplotlib.patches import Circle

    contacts = read_polydata(args.contacts)
    field = contacts["field_data"]
    a, b, _ = field["box"][0]
    offset = field["lees_edwards_offset"][0]
    strain = field["strain"][0]
    force = contacts["cell_data"]["normal_force"]
    points = contacts["points"]
    if len(points) != 2 * len(force):
        raise ValueError(f"{args.contacts}: {len(points)} points for {len(force)} lines")

    mean_force = sum(force) / len(force) if force else 0.0
    # Strongest last, so that they are drawn on top.
    strong = sorted((k for k, f in enumerate(force) if f > mean_force), key=lambda k: force[k])
    largest = max((force[k] for k in strong), default=1.0)
    segments, widths, colours = [], [], []
    for k in strong:
        p, q = points[2 * k], points[2 * k + 1]
        copies = [(0.0, 0.0)]
        shift = image_shift(q, a, b, offset)
        if shift != (0.0, 0.0):
            copies.append(shift)
        for dx, dy in copies:
            segments.append([(p[0] + dx, p[1] + dy), (q[0] + dx, q[1] + dy)])
            widths.append(3.0 * force[k] / largest)  # points: proportional to the force, 3 pt for the largest
            colours.append(force[k])

    figure, axes = plt.subplots(figsize=(7.0, 7.0 * b / a + 0.6))
    if args.particles:
        particles = read_polydata(args.particles)
        circles = [Circle((x, y), 0.5 * d) for (x, y, _), d in
                   zip(particles["points"], particles["point_data"]["diameter"])]
        axes.add_collection(PatchCollection(circles, facecolor="none", edgecolor="0.6", linewidth=0.3, alpha=0.35))
    lines = LineCollection(segments, linewidths=widths, cmap="inferno_r", capstyle="round")
    lines.set_array(colours)
    if strong:
        lines.set_clim(mean_force, largest)
    axes.add_collection(lines)
    colourbar = figure.colorbar(lines, ax=axes, fraction=0.046, pad=0.03)
    colourbar.set_label(r"normal force $F_n / (\rho D^3 \dot\gamma^2)$")
    axes.set_xlim(0.0, a)
    axes.set_ylim(0.0, b)
    axes.set_aspect("equal")
    axes.set_xlabel(r"$x / D$ (flow)")
    axes.set_ylabel(r"$y / D$ (gradient)")
    axes.set_title(f"strong-force network at strain {strain:.2f}: {len(strong)} of {len(force)} contacts "
                   f"above the mean force {mean_force:.3g}", fontsize=9)
    # The mark by which `shearstudy snapshot` knows the PNG as its own and may replace it (engine/cli/snapshot.cpp).
    figure.savefig(args.out, dpi=args.dpi, bbox_inches="tight",
                   metadata={"Software": "shearstudy snapshot (tools/force_network.py)"})
    plt.close(figure)
    return 0


if __name__ == "__main__":
    sys.exit(main())
