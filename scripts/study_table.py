#!/usr/bin/env python3
"""Prints the learnability study's table (docs/training.md) from the runs' log.jsonl files:
per arm, the steps and training time reached, the last training losses, and the last validation
(rotation acc@15 and translation acc@0.1 per N, F-score@0.05)."""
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
        views = {v["n"]: v for v in (val or {}).get("views", [])}
        cell = lambda n, key: f'{views[n][key]:.3f}' if n in views else "–"
        held = lambda key: f'{val[key]:.4f}' if val and key in val else "–"
        rows.append("| {} | {} | {:.0f} | {:.4f} | {:.4f} | {} | {} | {} | {} | {} | {} | {} |".format(
            log.parent.name, train["step"], train["time_s"] / 60, train["loss"]["diff"],
            train["loss"]["sdf"], held("loss_diff"), held("loss_sdf"), cell(2, "rotation_acc_15"), cell(4, "rotation_acc_15"),
            cell(8, "rotation_acc_15"), cell(8, "translation_acc_0.1"),
            f'{val["f_score_0.05"]:.3f}' if val and "f_score_0.05" in val else "–"))
    print("| arm | steps | min | L_diff | L_sdf | held-out L_diff | held-out L_sdf "
          "| rot@15 N=2 | N=4 | N=8 | trans@0.1 N=8 | F@0.05 |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    print("\n".join(rows))


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "/var/tmp/gcray-runs/study")
