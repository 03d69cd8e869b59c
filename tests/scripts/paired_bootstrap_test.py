#!/usr/bin/env python3
"""scripts/paired_bootstrap.py on reports made up here: a clear win shows an interval away from
0, two equal methods show 0, scene-to-scene spread widens the interval, and reports of another
protocol are refused. Usage: paired_bootstrap_test.py <path to scripts/paired_bootstrap.py>"""
import json
import os
import shutil
import subprocess
import sys
import tempfile

script = sys.argv[1]
tmp = tempfile.mkdtemp()
failures = []


def report(name, error_of, f_of=lambda scene: 0.5, scenes=20, seed=0):
    """A one-method report: one subset per scene and N in {2, 3}, pair errors error_of(scene)."""
    names = ["s%02d" % k for k in range(scenes)]
    subsets = []
    for n in (2, 3):
        for k, scene in enumerate(names):
            pairs = n * (n - 1)
            subsets.append({"method": name, "scene": scene, "n": n, "subset": 0,
                            "rotation_errors_deg": [error_of(k)] * pairs,
                            "surface": {"empty": False, "f_score_05": f_of(k),
                                        "chamfer_l1": 1.0 - f_of(k)}})
    path = os.path.join(tmp, "%s-%d.json" % (name, seed))
    with open(path, "w") as f:
        json.dump({"methods": [name], "scenes": names, "ns": [2, 3], "subsets_per_n": 1,
                   "seed": seed, "subsets": subsets}, f)
    return path


def run(*args):
    p = subprocess.run([sys.executable, script, *args], capture_output=True, text=True)
    return p.returncode, p.stdout + p.stderr


def rows(out):
    """{N: [cell, ...]} of the printed table."""
    table = {}
    for line in out.splitlines():
        parts = [c.strip() for c in line.strip("|").split("|")]
        if parts and parts[0].isdigit():
            table[int(parts[0])] = parts[1:]
    return table


def check(condition, what):
    if not condition:
        failures.append(what)


good = report("good", lambda k: 5.0, lambda k: 0.9)
bad = report("bad", lambda k: 30.0, lambda k: 0.4)
rc, out = run(good, bad, "--resamples", "200")
check(rc == 0, "a clear win: exit %d: %s" % (rc, out))
table = rows(out)
check(table.get(2, [""])[0] == "+1.000 [+1.000, +1.000]", "a clear win's acc@15: %s" % table.get(2))
check(table.get(3, ["", ""])[1] == "+0.500 [+0.500, +0.500]", "a clear win's F: %s" % table.get(3))

rc, out = run(good, good, "--resamples", "200")
check(rows(out).get(2, [""])[0] == "+0.000 [+0.000, +0.000]", "a method against itself: %s" % out)

# Half the scenes A gets right and B wrong, the other half the reverse: no winner, wide interval.
mixed_a = report("mixed_a", lambda k: 5.0 if k % 2 else 30.0)
mixed_b = report("mixed_b", lambda k: 30.0 if k % 2 else 5.0)
rc, out = run(mixed_a, mixed_b, "--resamples", "500")
cell = rows(out).get(2, [""])[0]
try:
    point, interval = cell.split(" [")
    lo, hi = (float(v) for v in interval.rstrip("]").split(", "))
    check(float(point) == 0.0 and lo < -0.1 and hi > 0.1, "a split result: %s" % cell)
except ValueError:
    failures.append("a split result: unreadable cell %r" % cell)

rc, out = run(good, report("other_seed", lambda k: 5.0, seed=1))
check(rc != 0 and "seed" in out, "another protocol not refused: %d %s" % (rc, out))
rc, out = run(good, os.path.join(tmp, "missing.json"))
check(rc != 0 and "missing.json" in out, "a missing report not named: %d %s" % (rc, out))

shutil.rmtree(tmp, ignore_errors=True)
for f in failures:
    print("FAIL:", f)
sys.exit(1 if failures else 0)
