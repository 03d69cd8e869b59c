#!/usr/bin/env python3
"""Checks gcray's model results against the independent PyTorch reference (gcray_reference.py).

    check_model.py --weights W.safetensors --batch B.safetensors --gcray G.safetensors
                   [--tol 1e-4] [--report out.json]

W is a gcray checkpoint (config JSON in __metadata__["config"]), B a batch (the inputs of
docs/model.md "Inputs of a batch"), G what gcray computed for them: the intermediates
(gcray_reference.REQUIRED_RESULTS, optionally any of OPTIONAL_RESULTS), the losses (shape []
or [1]) and `grad.<param>` = d loss.total / d param for every parameter. The reference runs in
float64 with autograd; each tensor is compared by the normalised max error
max|a - b| / max(max|b|, 1e-12), b the reference. Prints a table sorted by error; exit 0 if
every error <= tol and the names match, 1 otherwise, 77 (skip) when torch is missing.
"""

import argparse
import json
import math
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

try:
    import numpy as np
    import torch
except ImportError as exc:  # the test is skipped where the reference cannot run
    print(f"check_model.py: skipped: {exc}", file=sys.stderr)
    sys.exit(77)

import gcray_reference as ref  # noqa: E402
import st_minimal  # noqa: E402

LOSS_NAMES = ("loss.diff", "loss.sdf", "loss.eik", "loss.surf", "loss.total")


def reference_results(model, batch, cfg=None):
    """Every tensor check_model compares, computed by `model` in its own dtype: the
    intermediates and losses of forward_losses and grad.<name> of every parameter. Returns
    a dict name -> torch tensor (detached)."""
    model.zero_grad(set_to_none=True)
    res = ref.forward_losses(model, batch, cfg)
    res["loss.total"].backward()
    out = {k: v.detach() for k, v in res.items()}
    for name, p in model.named_parameters():
        out["grad." + name] = p.grad.detach().clone() if p.grad is not None else torch.zeros_like(p)
    model.zero_grad(set_to_none=True)
    return out


def normalised_error(a, b):
    """max|a - b| / max(max|b|, 1e-12); inf where a or b is not finite."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    if a.size == 0:
        return 0.0, 0.0
    if not (np.all(np.isfinite(a)) and np.all(np.isfinite(b))):
        return math.inf, float(np.max(np.abs(b))) if np.all(np.isfinite(b)) else math.inf
    max_ref = float(np.max(np.abs(b)))
    return float(np.max(np.abs(a - b))) / max(max_ref, 1e-12), max_ref


def compare(reference, gcray, tol):
    """Compares dict name -> array (gcray) against dict name -> tensor (reference).

    Required: every name of REQUIRED_RESULTS and every grad.*; OPTIONAL_RESULTS are compared
    when gcray has them; any other gcray name is an error. Returns (rows, problems)."""
    required = set(ref.REQUIRED_RESULTS) | {k for k in reference if k.startswith("grad.")}
    known = set(reference)
    problems = []
    for name in sorted(required - set(gcray)):
        problems.append(f"missing in gcray results: {name}")
    for name in sorted(set(gcray) - known):
        problems.append(f"unexpected name in gcray results: {name}")
    rows = []
    for name in sorted(set(gcray) & known):
        b = reference[name].detach().cpu().to(torch.float64).numpy()
        a = np.asarray(gcray[name])
        if name in LOSS_NAMES and a.shape in ((), (1,)):
            a = a.reshape(())
        if tuple(a.shape) != tuple(b.shape):
            problems.append(f"{name}: gcray shape {list(a.shape)}, reference shape {list(b.shape)}")
            rows.append({"name": name, "shape": list(b.shape), "error": math.inf,
                         "max_ref": float(np.max(np.abs(b))) if b.size else 0.0, "ok": False})
            continue
        err, max_ref = normalised_error(a, b)
        rows.append({"name": name, "shape": list(b.shape), "error": err, "max_ref": max_ref,
                     "ok": err <= tol})
    rows.sort(key=lambda r: (-r["error"], r["name"]))
    return rows, problems


def print_table(rows, tol, out=sys.stdout):
    width = max([len("tensor")] + [len(r["name"]) for r in rows])
    print(f"{'tensor':<{width}}  {'shape':<22} {'error':>10}  {'max|ref|':>10}", file=out)
    for r in rows:
        flag = "" if r["ok"] else "   FAIL"
        shape = "[" + ",".join(str(s) for s in r["shape"]) + "]"
        print(f"{r['name']:<{width}}  {shape:<22} {r['error']:>10.3e}  {r['max_ref']:>10.3e}{flag}",
              file=out)
    print(f"tolerance {tol:g}", file=out)


def run(weights, batch_path, gcray_path, tol=1e-4, report=None, threads=1, quiet=False):
    """Returns the exit code (0 pass, 1 fail)."""
    torch.set_num_threads(threads)
    model, cfg = ref.load_checkpoint(weights, dtype=torch.float64)
    batch = ref.load_batch(batch_path)
    gcray, _ = st_minimal.read(gcray_path)
    reference = reference_results(model, batch, cfg)
    rows, problems = compare(reference, gcray, tol)
    ok = not problems and all(r["ok"] for r in rows)
    if not quiet:
        print_table(rows, tol)
        for p in problems:
            print("ERROR: " + p)
        print("PASS" if ok else "FAIL")
    if report:
        with open(report, "w", encoding="utf-8") as f:
            json.dump({"pass": ok, "tolerance": tol, "problems": problems, "tensors": rows,
                       "config": cfg}, f, indent=1)
    return 0 if ok else 1


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--weights", required=True, help="gcray checkpoint (safetensors)")
    ap.add_argument("--batch", required=True, help="batch inputs (safetensors)")
    ap.add_argument("--gcray", required=True, help="gcray's results (safetensors)")
    ap.add_argument("--tol", type=float, default=1e-4)
    ap.add_argument("--report", help="write the comparison as JSON here")
    ap.add_argument("--threads", type=int, default=1, help="torch threads (default 1)")
    args = ap.parse_args(argv)
    try:
        return run(args.weights, args.batch, args.gcray, args.tol, args.report, args.threads)
    except (OSError, ValueError, KeyError) as exc:
        print(f"check_model.py: error: {exc}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
