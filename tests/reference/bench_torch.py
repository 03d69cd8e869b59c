#!/usr/bin/env python3
"""PyTorch (eager, float32, CPU) timings of the gcray network: the peer the C++ benchmark runs
beside itself in the same run.

    bench_torch.py [--config FILE] [--batch 8] [--views 4] [--threads 1] [--repeats 5]
                   [--warmup 1] [--infer-batch 1] [--sdf-points 1024] [--eik-points 256]

Times, each as the median over --repeats after --warmup untimed runs:
* train_step: forward_losses + backward + gradient clipping to norm 1 + AdamW, batch B, N views;
* denoiser_forward: the denoiser network alone (no grad) on B scenes of N views;
* reverse_step: one inference step, no grad: endpoint conditioning F_theta(e(R_t)), the
  denoiser, the DDPM ancestral update and the ray projection;
* inference: the whole reconstruction of --infer-batch scenes of N views: encoder + triplane
  once, then diffusion.steps reverse steps (gcray_reference.sample).
Weights are random (make_fake_case.randomize), data random; the model is built from --config
(TOML or JSON; default the built-in gcray defaults). Prints one JSON object.
"""

import argparse
import json
import os
import platform
import statistics
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

try:
    import numpy as np  # noqa: F401
    import torch
except ImportError as exc:
    print(f"bench_torch.py: skipped: {exc}", file=sys.stderr)
    sys.exit(77)

import gcray_reference as ref  # noqa: E402
import make_fake_case as mk  # noqa: E402


def timed(fn, repeats, warmup):
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append((time.perf_counter() - t0) * 1e3)
    return times


def summary(times, samples):
    med = statistics.median(times)
    return {"median_ms": med, "samples_per_s": samples / (med / 1e3), "samples": samples,
            "times_ms": times}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--config", help="TOML or JSON model config (default: gcray's defaults)")
    ap.add_argument("--batch", type=int, default=8, help="scenes per training batch (B)")
    ap.add_argument("--views", type=int, default=4, help="views per scene (N)")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--warmup", type=int, default=1)
    ap.add_argument("--infer-batch", type=int, default=1, help="scenes per inference run")
    ap.add_argument("--sdf-points", type=int, default=1024, help="Q per scene")
    ap.add_argument("--eik-points", type=int, default=256, help="E per scene")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--skip-inference", action="store_true")
    ap.add_argument("--only", choices=("all", "train", "infer"), default="all",
                    help="train: the training step alone; infer: the denoiser, reverse step and "
                         "inference alone")
    args = ap.parse_args(argv)

    torch.set_num_threads(args.threads)
    try:
        torch.set_num_interop_threads(1)
    except RuntimeError:
        pass
    torch.manual_seed(args.seed)
    cfg = ref.load_config(args.config) if args.config else ref.normalize_config({})
    model = ref.GCRayNet(cfg)
    mk.randomize(model, args.seed)
    model = model.float()
    n_params = sum(p.numel() for p in model.parameters())
    schedule = ref.Schedule(cfg)
    b, n = args.batch, args.views
    batch = mk.random_batch(cfg, b, n, args.sdf_points, args.eik_points, args.seed + 1)
    batch = ref.prepare_batch(batch, torch.float32)

    opt = torch.optim.AdamW(model.parameters(), lr=1e-4, weight_decay=0.01)

    def train_step():
        opt.zero_grad(set_to_none=True)
        res = ref.forward_losses(model, batch, cfg, schedule)
        res["loss.total"].backward()
        torch.nn.utils.clip_grad_norm_(model.parameters(), 1.0)
        opt.step()

    out = {
        "bench": "torch",
        "torch": torch.__version__,
        "host": platform.processor() or platform.machine(),
        "threads": torch.get_num_threads(),
        "config": cfg["model"]["name"],
        "parameters": n_params,
        "batch": b, "views": n, "tokens_per_scene": None,
        "sdf_points": args.sdf_points, "eik_points": args.eik_points,
        "repeats": args.repeats, "warmup": args.warmup,
    }
    if args.only in ("all", "train"):
        out["train_step"] = summary(timed(train_step, args.repeats, args.warmup), b)
    if args.only == "train":
        print(json.dumps(out))
        return 0

    side = cfg["model"]["image_size"] // cfg["model"]["patch"]
    m = n * side * side
    out["tokens_per_scene"] = m
    cf = ref.cond_channels(cfg)
    g = torch.Generator().manual_seed(args.seed + 2)
    with torch.no_grad():
        f_i = model.encoder(batch["images"])
        _, planes = model.triplane(f_i)
        r_t = torch.randn(b, m, 7, generator=g)
        s_e = torch.randn(b, m, generator=g)
        f_e = torch.randn(b, m, cf, generator=g)
        t = torch.full((b,), schedule.steps // 2, dtype=torch.long)
        ndc = ref.patch_ndc(side, torch.float32).repeat(n, 1)

        def denoiser_forward():
            model.denoiser(r_t, f_i, s_e, f_e, t, ndc)

        def reverse_step():
            _, r0_hat = ref.denoise_step(model, r_t, t, f_i, planes, ndc, schedule)
            r0_hat = ref.project_rays(r0_hat)
            c0 = schedule.take(schedule.post_c0, t, torch.float32)
            ct = schedule.take(schedule.post_ct, t, torch.float32)
            sd = torch.sqrt(schedule.take(schedule.post_var, t, torch.float32))
            return c0 * r0_hat + ct * r_t + sd * torch.randn(b, m, 7, generator=g)

        out["denoiser_forward"] = summary(timed(denoiser_forward, args.repeats, args.warmup), b)
        out["reverse_step"] = summary(timed(reverse_step, args.repeats, args.warmup), b)

    if not args.skip_inference:
        images = batch["images"][:1].expand(args.infer_batch, -1, -1, -1, -1).contiguous()

        def inference():
            with torch.no_grad():
                ref.sample(model, images, generator=g, schedule=schedule)

        out["inference"] = summary(timed(inference, args.repeats, args.warmup), args.infer_batch)
        out["inference"]["steps"] = schedule.steps
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
