#!/usr/bin/env python3
"""Is method A better than method B on the same scenes? A paired scene bootstrap of two reports.

    scripts/paired_bootstrap.py A.json B.json [--resamples 2000] [--seed 0]

A and B are `gcray eval --out` reports (or --merges) of one method each, run on the same scenes,
N, subsets and seed. For each N it prints A − B of rotation acc@15 (over the camera pairs of all
subsets), of F-score@0.05 and of CD-L1 (over the subsets whose surface was scored), each with a
95 % interval from resampling *scenes* with replacement: the subsets and pairs of one scene are
not independent samples, so resampling them would make the interval too narrow. An interval
that holds 0 means the two methods are not told apart by these scenes.
"""
import argparse
import json
import random
import sys


def load(path):
    try:
        with open(path) as f:
            report = json.load(f)
    except (OSError, ValueError) as e:
        sys.exit("paired_bootstrap: %s: %s" % (path, e))
    if len(report.get("methods", [])) != 1:
        sys.exit("paired_bootstrap: %s: needs a report of one method, it has %s"
                 % (path, report.get("methods")))
    return report


def per_scene(report):
    """{(scene, n): [pairs, pairs within 15°, F@0.05 list, CD list]} from the report's subsets."""
    cells = {}
    for s in report["subsets"]:
        c = cells.setdefault((s["scene"], s["n"]), [0, 0, [], []])
        errors = s.get("rotation_errors_deg")
        if errors is None:
            sys.exit("paired_bootstrap: a subset without rotation_errors_deg (an older report)")
        c[0] += len(errors)
        c[1] += sum(1 for e in errors if e < 15.0)
        surface = s.get("surface")
        if surface and not surface.get("empty", False):
            c[2].append(surface["f_score_05"])
            c[3].append(surface["chamfer_l1"])
    return cells


def statistic(cells, scenes, n):
    pairs = sum(cells[(sc, n)][0] for sc in scenes)
    hits = sum(cells[(sc, n)][1] for sc in scenes)
    f = [v for sc in scenes for v in cells[(sc, n)][2]]
    cd = [v for sc in scenes for v in cells[(sc, n)][3]]
    mean = lambda xs: sum(xs) / len(xs) if xs else float("nan")
    return (hits / pairs if pairs else float("nan"), mean(f), mean(cd))


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("a")
    ap.add_argument("b")
    ap.add_argument("--resamples", type=int, default=2000)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    ra, rb = load(args.a), load(args.b)
    for key in ("scenes", "ns", "subsets_per_n", "seed"):
        if ra[key] != rb[key]:
            sys.exit("paired_bootstrap: the reports differ in %s: not the same protocol" % key)
    ca, cb = per_scene(ra), per_scene(rb)
    scenes = ra["scenes"]
    rng = random.Random(args.seed)
    draws = [[rng.choice(scenes) for _ in scenes] for _ in range(args.resamples)]
    names = ("rotation acc@15", "F-score@0.05", "CD-L1")
    print("A = %s\nB = %s\n%d scenes, %d scene resamples; A − B [95 %% interval]\n"
          % (ra["methods"][0], rb["methods"][0], len(scenes), args.resamples))
    print("| N | " + " | ".join(names) + " |")
    print("|---:|" + "---|" * len(names))
    for n in ra["ns"]:
        point = [x - y for x, y in zip(statistic(ca, scenes, n), statistic(cb, scenes, n))]
        boots = [[x - y for x, y in zip(statistic(ca, d, n), statistic(cb, d, n))] for d in draws]
        cells = []
        for k in range(len(names)):
            values = sorted(b[k] for b in boots if b[k] == b[k])
            if point[k] != point[k] or not values:
                cells.append("–")
                continue
            lo = values[int(0.025 * (len(values) - 1))]
            hi = values[int(0.975 * (len(values) - 1))]
            digits = 4 if names[k] == "CD-L1" else 3  # CD differences are thousandths
            cells.append("%+.*f [%+.*f, %+.*f]" % (digits, point[k], digits, lo, digits, hi))
        print("| %d | %s |" % (n, " | ".join(cells)))


if __name__ == "__main__":
    main()
