#!/usr/bin/env python3
"""Writes a random test case for check_model.py: a checkpoint with random weights and a batch.

    make_fake_case.py [--config FILE.toml|FILE.json] --weights W.safetensors --batch B.safetensors
                      [--scenes 2] [--views 2] [--sdf-points 24] [--eik-points 16] [--seed 1]
                      [--gcray G.safetensors [--perturb NAME] [--perturb-scale 1e-2]]

The weights are random everywhere (adaLN and final.linear included, unlike gcray's adaLN-Zero
initialisation) so that every path of the network carries signal. The batch has plausible
rays (unit directions, moments orthogonal to them, depths >= 0, zero depth on background),
images in [-1, 1], sample points partly outside the triplane cube (to exercise clamping).
With --gcray it also writes the reference's own float32 results in gcray's dump format (a
fixture for check_model.py and for the C++ test's development); --perturb NAME adds
perturb-scale * max|x| to one element of that tensor, to make a case that must fail.
Without --config a tiny built-in config is used (TINY_CONFIG).
"""

import argparse
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

try:
    import numpy as np
    import torch
except ImportError as exc:
    print(f"make_fake_case.py: skipped: {exc}", file=sys.stderr)
    sys.exit(77)

import gcray_reference as ref  # noqa: E402
import st_minimal  # noqa: E402

# Small enough for a 2-core machine, with every structure present: 2 encoder blocks, a cross
# and a self block, query_res < resolution (resampling), 2 SDF layers, 2 DiT blocks.
TINY_CONFIG = {
    "model": {"name": "fake-tiny", "image_size": 16, "patch": 4, "max_views": 4},
    "encoder": {"width": 32, "depth": 2, "mlp_ratio": 2, "conv_stem": 0},
    "triplane": {"width": 32, "query_res": 3, "cross_blocks": 1, "self_blocks": 1,
                 "mlp_ratio": 2, "channels": 4, "resolution": 7, "bound": 1.5},
    "sdf": {"hidden": 16, "layers": 2, "beta": 100.0, "reduce": "sum"},
    "denoiser": {"width": 64, "depth": 2, "mlp_ratio": 2, "prediction": "x0",
                 "sdf_condition": True, "detach_condition": False},
    "diffusion": {"steps": 100, "beta_start": 1e-4, "beta_end": 0.2},
    # eik_step 0.05 rather than gcray's default 0.01: L_eik's central differences divide f32
    # rounding of F_theta by 2h, so with h = 0.01 a float32 run differs from float64 by ~1e-4
    # (normalised) in the triplane gradients, by ~1e-5 with h = 0.05.
    "loss": {"lambda_sdf": 1.0, "lambda_eik": 0.1, "lambda_surf": 0.1, "eik_step": 0.05},
}


def randomize(model, seed):
    """Random weights: 2-D weights uniform with variance 1/fan_in, biases normal(0, 0.1),
    LayerNorm weights 1 + normal(0, 0.1), queries and view embeddings normal(0, 0.5)."""
    g = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for name, p in model.named_parameters():
            if name.endswith("queries") or name.endswith("view_embed.weight"):
                p.copy_(torch.randn(p.shape, generator=g) * 0.5)
            elif p.dim() >= 2:
                fan_in = int(np.prod(p.shape[1:]))
                a = (3.0 / fan_in) ** 0.5
                p.copy_((torch.rand(p.shape, generator=g) * 2 - 1) * a)
            elif ".norm" in name or "norm1" in name or "norm2" in name or "norm_" in name:
                if name.endswith("weight"):
                    p.copy_(1 + 0.1 * torch.randn(p.shape, generator=g))
                else:
                    p.copy_(0.1 * torch.randn(p.shape, generator=g))
            else:
                p.copy_(0.1 * torch.randn(p.shape, generator=g))


def random_batch(cfg, scenes, views, sdf_points, eik_points, seed):
    """A batch dict of numpy arrays (float32, t int32) for cfg."""
    rng = np.random.default_rng(seed)
    i = cfg["model"]["image_size"]
    side = i // cfg["model"]["patch"]
    l = side * side
    bound = cfg["triplane"]["bound"]
    b, n = scenes, views
    v = rng.normal(size=(b, n, l, 3))
    v /= np.linalg.norm(v, axis=-1, keepdims=True)
    p = rng.uniform(-0.8, 0.8, size=(b, n, l, 3))
    m = np.cross(p, v)
    fg = (rng.uniform(size=(b, n, l)) < 0.6).astype(np.float64)
    d = rng.uniform(-0.5, 0.8, size=(b, n, l)) * fg
    rays = np.concatenate([v, m, d[..., None]], axis=-1)
    batch = {
        "images": rng.uniform(-1, 1, size=(b, n, i, i, 3)),
        "rays": rays,
        "fg": fg,
        "t": rng.integers(0, cfg["diffusion"]["steps"], size=(b,)),
        "noise": rng.normal(size=(b, n, l, 7)),
        "sdf_points": rng.uniform(-1.1 * bound, 1.1 * bound, size=(b, sdf_points, 3)),
        "sdf_values": rng.uniform(-0.3, 0.3, size=(b, sdf_points)),
        "eik_points": rng.uniform(-0.9 * bound, 0.9 * bound, size=(b, eik_points, 3)),
    }
    out = {k: np.asarray(x, dtype=np.float32) for k, x in batch.items() if k != "t"}
    out["t"] = np.asarray(batch["t"], dtype=np.int32)
    return out


def gcray_dump(model, batch, cfg):
    """The reference's own results in gcray's dump format (numpy float32; losses shape [])."""
    import check_model
    res = check_model.reference_results(model, batch, cfg)
    return {k: v.detach().cpu().to(torch.float32).numpy() for k, v in res.items()}


def make_case(cfg, weights_path, batch_path, scenes=2, views=2, sdf_points=24, eik_points=16,
              seed=1, gcray_path=None, perturb=None, perturb_scale=1e-2):
    """Writes the case; returns (model as float32, batch)."""
    cfg = ref.normalize_config(cfg)
    model = ref.GCRayNet(cfg)
    randomize(model, seed)
    ref.save_checkpoint(model, weights_path)
    batch = random_batch(cfg, scenes, views, sdf_points, eik_points, seed + 1000)
    ref.save_batch(batch, batch_path)
    if gcray_path:
        # the model as gcray would have it: the checkpoint's float32 weights
        model32, _ = ref.load_checkpoint(weights_path, dtype=torch.float32)
        dump = gcray_dump(model32, batch, cfg)
        if perturb:
            if perturb not in dump:
                raise ValueError(f"--perturb {perturb}: no such result")
            x = dump[perturb].copy()
            flat = x.reshape(-1)
            scale = float(np.max(np.abs(flat))) if flat.size else 0.0
            flat[flat.size // 2] += perturb_scale * max(scale, 1e-12)
            dump[perturb] = flat.reshape(x.shape)
        st_minimal.write(gcray_path, dump)
    return model, batch


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--config", help="TOML or JSON config (default: the built-in tiny one)")
    ap.add_argument("--weights", required=True)
    ap.add_argument("--batch", required=True)
    ap.add_argument("--scenes", type=int, default=2, help="B")
    ap.add_argument("--views", type=int, default=2, help="N")
    ap.add_argument("--sdf-points", type=int, default=24, help="Q")
    ap.add_argument("--eik-points", type=int, default=16, help="E")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--gcray", help="also write the reference's float32 results here")
    ap.add_argument("--perturb", help="perturb this tensor of the --gcray results")
    ap.add_argument("--perturb-scale", type=float, default=1e-2)
    ap.add_argument("--threads", type=int, default=1)
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)
    cfg = ref.load_config(args.config) if args.config else TINY_CONFIG
    make_case(cfg, args.weights, args.batch, args.scenes, args.views, args.sdf_points,
              args.eik_points, args.seed, args.gcray, args.perturb, args.perturb_scale)
    return 0


if __name__ == "__main__":
    sys.exit(main())
