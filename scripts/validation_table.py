#!/usr/bin/env python3
"""Prints a run's validation history (its log.jsonl) as the Markdown table of docs/training.md:
per validation, the step, training minutes, held-out L_diff at t = 10 / 50 / 90, rotation acc@15
/ acc@30 / median error per N, F-score@0.05 and CD-L1.

    scripts/validation_table.py RUN [--every K]

--every K keeps every K-th validation (the last one always)."""
import json
import pathlib
import sys


def main(argv):
    if not argv or argv[0] in ("-h", "--help"):
        print(__doc__)
        return 0 if argv else 1
    run = pathlib.Path(argv[0])
    every = int(argv[argv.index("--every") + 1]) if "--every" in argv else 1
    log = run / "log.jsonl"
    if not log.is_file():
        print(f"validation_table: {log}: no such file", file=sys.stderr)
        return 2
    vals = []
    for number, line in enumerate(log.read_text().splitlines(), 1):
        if not line.strip():
            continue
        try:
            record = json.loads(line)
        except json.JSONDecodeError as e:
            print(f"validation_table: {log}:{number}: {e}", file=sys.stderr)
            return 2
        if record.get("type") == "val":
            vals.append(record)
    # A resumed run validates a step again only if it stopped right at it: keep the last.
    by_step = {v["step"]: v for v in vals}
    vals = [by_step[s] for s in sorted(by_step)]
    if every > 1:
        vals = [v for i, v in enumerate(vals) if (i + 1) % every == 0 or i == len(vals) - 1]
    print("| step | min | held-out L_diff t=10 / 50 / 90 | rotation acc@15 · acc@30 · median, "
          "N = 2 / 4 / 8 | F@0.05 | CD-L1 |")
    print("|---|---|---|---|---|---|")
    for v in vals:
        t = v.get("loss_diff_t", {})
        losses = " / ".join(f"{t[k]:.4f}" if k in t else "–" for k in ("10", "50", "90"))
        views = {x["n"]: x for x in v.get("views", [])}
        rot = " / ".join(
            f"{views[n]['rotation_acc_15']:.3f} · {views[n]['rotation_acc_30']:.3f} · "
            f"{views[n]['rotation_median_deg']:.0f}°" if n in views else "–"
            for n in (2, 4, 8))
        f05 = f"{v['f_score_0.05']:.3f}" if "f_score_0.05" in v else "–"
        cd = f"{v['chamfer_l1']:.3f}" if "chamfer_l1" in v else "–"
        print(f"| {v['step']} | {v['time_s'] / 60:.0f} | {losses} | {rot} | {f05} | {cd} |")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
