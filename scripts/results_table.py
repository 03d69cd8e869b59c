#!/usr/bin/env python3
"""One compact table of a `gcray eval --out` report (or a --merge of several), for docs/results.md.

    scripts/results_table.py REPORT.json [--label METHOD=NAME ...] [--surface]

Rows: per method, rotation acc@15, acc@30 and the median pair error (where the report keeps the
pairs' angles), translation acc@0.1, aligned-centre acc@0.1 and the share of views registered;
with --surface also F-score@0.05 and CD-L1 for the methods with meshes (on the subsets whose
surface was scored). Columns: N. Every number is the report's own aggregate, read, not redone.
"""
import argparse
import json
import sys


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("report")
    ap.add_argument("--label", action="append", default=[],
                    help="METHOD=NAME: print NAME for the report's method METHOD")
    ap.add_argument("--surface", action="store_true", help="add F@0.05 and CD-L1 rows")
    a = ap.parse_args()
    try:
        with open(a.report) as f:
            report = json.load(f)
    except (OSError, ValueError) as e:
        sys.exit("results_table: %s: %s" % (a.report, e))
    labels = {}
    for spec in a.label:
        method, sep, name = spec.partition("=")
        if not sep or method not in report["methods"]:
            sys.exit("results_table: --label %s: the report's methods are %s"
                     % (spec, ", ".join(report["methods"])))
        labels[method] = name
    ns = report["ns"]
    cell = {(g["method"], g["n"]): g for g in report["aggregates"]}

    def row(method, metric, value):
        cells = []
        for n in ns:
            g = cell.get((method, n))
            v = value(g) if g and g["subsets"] > 0 else None
            cells.append("–" if v is None else v)
        return "| %s | %s | %s |" % (labels.get(method, method), metric, " | ".join(cells))

    def pairs(key, fmt):
        return lambda g: fmt % g["rotation_pairs"][key] if "rotation_pairs" in g else None

    def surface(key):
        return lambda g: "%.3f" % g["surface"][key] if "surface" in g else None

    print("| method | metric | " + " | ".join("N=%d" % n for n in ns) + " |")
    print("|---|---|" + "---:|" * len(ns))
    for m in report["methods"]:
        print(row(m, "rotation acc@15", lambda g: "%.3f" % g["rotation_accuracy"]))
        print(row(m, "rotation acc@30", pairs("acc_30", "%.3f")))
        print(row(m, "median rotation error", pairs("median_deg", "%.0f°")))
        print(row(m, "translation acc@0.1", lambda g: "%.3f" % g["translation_accuracy"]))
        print(row(m, "centre acc@0.1", lambda g: "%.3f" % g["centre_accuracy"]))
        print(row(m, "views registered",
                  lambda g: "%d %%" % round(100.0 * g["registered"] / max(1, g["cameras"]))))
        if a.surface and any("surface" in g for g in report["aggregates"] if g["method"] == m):
            print(row(m, "F-score@0.05", surface("f_score_05")))
            print(row(m, "CD-L1", surface("chamfer_l1")))


if __name__ == "__main__":
    main()
