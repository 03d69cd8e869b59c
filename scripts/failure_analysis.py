#!/usr/bin/env python3
"""Where a method fails, from a `gcray eval --out` report (docs/results.md, issue 10).

    scripts/failure_analysis.py REPORT.json DATA_DIR METHOD [--worst K]

Prints Markdown: rotation acc@15, the median pair rotation error (where the report keeps the
pairs' angles) and, where the method has meshes, F-score@0.05, per N and per object kind; then
the K worst scenes, one per line as `WORST scene_folder`, for scripts/failure-previews.sh to
picture. Worst: the largest median pair error over all the scene's subsets (acc@15 ties at 0
for most scenes of a method far from it), else the lowest mean acc@15; ties by F-score.

Kinds: procedural scenes by colour (solid texture or uniform albedo: object.json's header, see
model/scenes/procedural.hpp) and part count; mesh scenes by their mesh's name.
"""
import argparse
import collections
import json
import os
import sys


def kind_of(scene_dir):
    obj = os.path.join(scene_dir, "object.json")
    if not os.path.exists(obj):
        return "mesh " + os.path.basename(scene_dir)
    with open(obj) as f:
        flat = json.load(f)["flat"]
    # Header of the flat layout: [0] part count, [1] colour mode (0 uniform, 4 solid texture).
    parts, mode = int(flat[0]), int(flat[1])
    colour = {0: "uniform", 4: "textured"}.get(mode, "mode %d" % mode)
    return "%s, %d parts" % (colour, parts)


def mean(values):
    return sum(values) / len(values) if values else float("nan")


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("report")
    ap.add_argument("data")
    ap.add_argument("method")
    ap.add_argument("--worst", type=int, default=5)
    a = ap.parse_args()
    try:
        with open(a.report) as f:
            report = json.load(f)
    except (OSError, ValueError) as e:
        sys.exit("failure_analysis: %s: %s" % (a.report, e))
    rows = [s for s in report["subsets"] if s["method"] == a.method]
    if not rows:
        sys.exit("failure_analysis: %s has no subsets of method %s (it has %s)"
                 % (a.report, a.method, ", ".join(report["methods"])))
    kinds = {name: kind_of(os.path.join(a.data, name)) for name in report["scenes"]}
    has_surface = any("surface" in s for s in rows)
    has_angles = all(s.get("rotation_errors_deg") for s in rows)

    def f05(s):
        return s["surface"]["f_score_05"] if "surface" in s else None

    by_n = collections.defaultdict(list)
    by_kind = collections.defaultdict(list)
    by_scene = collections.defaultdict(list)
    for s in rows:
        by_n[s["n"]].append(s)
        by_kind[kinds[s["scene"]]].append(s)
        by_scene[s["scene"]].append(s)

    def median_error(subsets):
        # The upper median over the pairs, as gcray eval's tables give it.
        angles = sorted(e for s in subsets for e in s["rotation_errors_deg"])
        return angles[len(angles) // 2]

    def line(label, subsets):
        cells = [label, str(len(subsets)), "%.3f" % mean([s["rotation_accuracy"] for s in subsets])]
        if has_angles:
            cells.append("%.1f°" % median_error(subsets))
        cells.append("%.3f" % mean([s["translation_accuracy"] for s in subsets]))
        if has_surface:
            cells.append("%.3f" % mean([f05(s) for s in subsets if f05(s) is not None]))
        return "| " + " | ".join(cells) + " |"

    head = ("| {} | subsets | rot acc@15 |" + (" median rot error |" if has_angles else "") +
            " trans acc@0.1 |" + (" F@0.05 |" if has_surface else ""))
    rule = "|---|---:|---:|" + ("---:|" if has_angles else "") + "---:|" + ("---:|" if has_surface else "")
    print("#### %s per N\n" % a.method)
    print(head.format("N"))
    print(rule)
    for n in sorted(by_n):
        print(line(str(n), by_n[n]))
    print("\n#### %s per object kind\n" % a.method)
    print(head.format("kind"))
    print(rule)
    for k in sorted(by_kind, key=lambda k: -len(by_kind[k])):
        print(line(k, by_kind[k]))

    def badness(scene):
        subsets = by_scene[scene]
        fs = [f05(s) for s in subsets if f05(s) is not None]
        f = mean(fs) if fs else 0.0
        if has_angles:
            return (-median_error(subsets), f)
        return (mean([s["rotation_accuracy"] for s in subsets]), f)

    worst = sorted(by_scene, key=badness)[: a.worst]
    print("\n#### The %d worst scenes of %s\n" % (len(worst), a.method))
    print(head.format("scene (kind)"))
    print(rule)
    for scene in worst:
        print(line("%s (%s)" % (scene, kinds[scene]), by_scene[scene]))
    print()
    for scene in worst:
        print("WORST " + os.path.join(a.data, scene))


if __name__ == "__main__":
    main()
