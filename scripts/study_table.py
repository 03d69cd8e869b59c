#!/usr/bin/env python3
"""Prints the learnability study's table (docs/training.md) from the runs' log.jsonl files:
per arm, the steps and training time reached, the last training losses, and the last validation:
held-out L_diff per timestep, rotation acc@15 / acc@30 / median error per N, translation acc@0.1
at N = 8 and F-score@0.05. ARM.revalidate.json beside an arm's folder (from
`gcray train --validate`, for arms validated before a metric existed) replaces its last val."""
import json
import pathlib
import sys


def last(records, kind):
    found = [r for r in records if r.get("type") == kind]
    return found[-1] if found else None


def main(folder):
    rows = []
    for log in sorted(pathlib.Path(folder).glob("*/log.jsonl")):
        records = [json.loads(line) for line in log.read_text().splitlines() if line.strip()]
        train, val = last(records, "train"), last(records, "val")
        if train is None:
            continue
        again = log.parent.parent / (log.parent.name + ".revalidate.json")
        if again.exists():
            val = json.loads(again.read_text())
        views = {v["n"]: v for v in (val or {}).get("views", [])}

        def cell(n, key, fmt="{:.3f}"):
            return fmt.format(views[n][key]) if n in views and key in views[n] else "–"

        per_t = (val or {}).get("loss_diff_t", {})
        t_cell = lambda t: f"{per_t[t]:.4f}" if t in per_t else "–"
        rot = " / ".join(f"{cell(n, 'rotation_acc_15')} · {cell(n, 'rotation_acc_30')} · "
                         f"{cell(n, 'rotation_median_deg', '{:.0f}°')}" for n in (2, 4, 8))
        rows.append("| {} | {} | {:.0f} | {:.4f} | {} / {} / {} | {} | {} | {} |".format(
            log.parent.name, train["step"], train["time_s"] / 60, train["loss"]["diff"],
            t_cell("10"), t_cell("50"), t_cell("90"), rot, cell(8, "translation_acc_0.1"),
            f'{val["f_score_0.05"]:.3f}' if val and "f_score_0.05" in val else "–"))
    print("| arm | steps | min | train L_diff | held-out L_diff t=10 / 50 / 90 "
          "| rotation acc@15 · acc@30 · median, N = 2 / 4 / 8 | trans@0.1 N=8 | F@0.05 |")
    print("|---|---|---|---|---|---|---|---|")
    print("\n".join(rows))


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "/var/tmp/gcray-runs/study")
