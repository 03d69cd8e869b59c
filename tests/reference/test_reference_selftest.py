#!/usr/bin/env python3
"""Self-test of the PyTorch reference and its tools (plain Python; exit 0 pass, 1 fail, 77 skip).

* The reference's hand-written pieces against PyTorch's own (LayerNorm, tanh GELU, softplus,
  attention, align-corners resampling vs F.interpolate, the triplane lookup vs F.grid_sample
  with border padding, patchify order) and a gradcheck of the lookup.
* Checkpoint names and shapes as docs/model.md lists them; config parsing (TOML, JSON, errors).
* The switches: sdf_condition = false gives zero conditioning, detach_condition = true stops
  the denoiser's gradient into F_theta, sum(fg) = 0 gives L_surf = 0.
* check_model.py against itself: a random case (make_fake_case.py) whose gcray results are the
  reference's own float32 run must pass for several configs; a perturbed, a truncated and an
  over-full result file must fail; the command line gives 0 and 1.
* A short DDPM sampling run gives finite rays with unit directions.
"""

import copy
import os
import subprocess
import sys
import tempfile
import traceback

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)

try:
    import numpy as np
    import torch
    import torch.nn.functional as F
except ImportError as exc:
    print(f"test_reference_selftest.py: skipped: {exc}")
    sys.exit(77)

import check_model  # noqa: E402
import gcray_reference as ref  # noqa: E402
import make_fake_case as mk  # noqa: E402
import st_minimal  # noqa: E402

torch.set_num_threads(1)
FAILURES = []


def check(cond, what):
    if not cond:
        FAILURES.append(what)
        print("FAIL: " + what)


def close(a, b, tol=1e-12):
    a, b = a.detach().double(), b.detach().double()
    return a.shape == b.shape and float((a - b).abs().max()) <= tol * max(1.0, float(b.abs().max()))


def test_pieces():
    g = torch.Generator().manual_seed(3)
    x = torch.randn(5, 7, 40, dtype=torch.float64, generator=g)
    ln = ref.LayerNorm(40).double()
    with torch.no_grad():
        ln.weight.copy_(torch.randn(40, generator=g))
        ln.bias.copy_(torch.randn(40, generator=g))
    check(close(ln(x), F.layer_norm(x, (40,), ln.weight, ln.bias, 1e-5)), "LayerNorm")
    check(close(ref.LayerNorm(40, affine=False)(x), F.layer_norm(x, (40,), eps=1e-5)),
          "LayerNorm no affine")
    check(close(ref.gelu_tanh(x), F.gelu(x, approximate="tanh")), "GELU tanh")
    z = torch.randn(1000, dtype=torch.float64, generator=g) * 0.5
    check(close(ref.softplus_beta(z, 100.0), F.softplus(z, beta=100.0)), "softplus beta")
    check(close(ref.silu(x), F.silu(x)), "SiLU")

    # attention: heads are consecutive 32-column blocks
    q = torch.randn(2, 5, 64, dtype=torch.float64, generator=g)
    k = torch.randn(2, 9, 64, dtype=torch.float64, generator=g)
    v = torch.randn(2, 9, 64, dtype=torch.float64, generator=g)
    heads = []
    for h in range(2):
        sl = slice(32 * h, 32 * h + 32)
        p = torch.softmax(q[..., sl] @ k[..., sl].transpose(1, 2) / 32 ** 0.5, dim=-1)
        heads.append(p @ v[..., sl])
    check(close(ref.attention(q, k, v), torch.cat(heads, -1)), "attention heads")

    # resampling: align_corners bilinear == F.interpolate
    pq = torch.randn(2, 3, 3, 3, 5, dtype=torch.float64, generator=g)
    w = ref.align_corners_matrix(7, 3, torch.float64)
    fine = torch.einsum("ri,bpijc,sj->bprsc", w, pq, w)
    want = F.interpolate(pq.permute(0, 1, 4, 2, 3).reshape(6, 5, 3, 3), size=(7, 7),
                         mode="bilinear", align_corners=True)
    want = want.reshape(2, 3, 5, 7, 7).permute(0, 1, 3, 4, 2)
    check(close(fine, want), "plane resampling vs F.interpolate(align_corners=True)")
    check(close(ref.align_corners_matrix(4, 4, torch.float64), torch.eye(4, dtype=torch.float64)),
          "resampling R == Rq is the identity")

    # lookup vs grid_sample (align_corners, border = clamping): plane (a, b) at [row b][col a]
    planes = torch.randn(2, 3, 6, 6, 4, dtype=torch.float64, generator=g)
    bound = 1.5
    pts = (torch.rand(2, 50, 3, dtype=torch.float64, generator=g) * 2 - 1) * 1.3 * bound
    got = ref.triplane_lookup(planes, pts, bound, "concat")
    parts = []
    for p, (ia, ib) in enumerate(((0, 1), (0, 2), (1, 2))):
        grid = torch.stack([pts[..., ia], pts[..., ib]], -1).unsqueeze(1) / bound  # [B,1,K,2]
        img = planes[:, p].permute(0, 3, 1, 2)  # [B, C, rows, cols]
        s = F.grid_sample(img, grid, mode="bilinear", padding_mode="border", align_corners=True)
        parts.append(s[:, :, 0].permute(0, 2, 1))
    check(close(got, torch.cat(parts, -1)), "triplane lookup vs grid_sample")
    check(close(ref.triplane_lookup(planes, pts, bound, "sum"), parts[0] + parts[1] + parts[2]),
          "triplane lookup sum")
    # one hand-computed texel: the point (a, b) = corner (-bound, +bound) is [row R-1][col 0]
    corner = torch.tensor([[[-bound, bound, -bound]]], dtype=torch.float64).repeat(2, 1, 1)
    f = ref.triplane_lookup(planes, corner, bound, "concat")
    check(close(f[:, 0, 0:4], planes[:, 0, 5, 0]), "xy lookup at (-B, +B) is texel [R-1][0]")
    check(close(f[:, 0, 4:8], planes[:, 1, 0, 0]), "xz lookup at (-B, -B) is texel [0][0]")
    check(close(f[:, 0, 8:12], planes[:, 2, 0, 5]), "yz lookup at (+B, -B) is texel [0][R-1]")

    inside = (torch.rand(1, 6, 3, dtype=torch.float64, generator=g) * 2 - 1) * bound * 0.9
    pl = torch.randn(1, 3, 4, 4, 2, dtype=torch.float64, generator=g)
    ok = torch.autograd.gradcheck(lambda a, b: ref.triplane_lookup(a, b, bound, "concat"),
                                  (pl.requires_grad_(), inside.requires_grad_()))
    check(ok, "lookup gradcheck")

    # positions and patch order
    pos = ref.sincos_2d(8, 3, torch.float64)
    sy, sx = 1, 2
    om = torch.tensor([1.0, 0.01], dtype=torch.float64)
    want = torch.cat([torch.sin(sx * om), torch.cos(sx * om), torch.sin(sy * om), torch.cos(sy * om)])
    check(close(pos[sy * 3 + sx], want), "2-D sin-cos positions")
    ndc = ref.patch_ndc(2, torch.float64)
    check(close(ndc, torch.tensor([[-.5, -.5], [.5, -.5], [-.5, .5], [.5, .5]], dtype=torch.float64)),
          "ndc order (x, y), row-major")
    fr = ref.timestep_freq(torch.tensor([3]), 4, torch.float64)
    w = torch.tensor([1.0, 0.01], dtype=torch.float64)
    check(close(fr[0], torch.cat([torch.cos(3 * w), torch.sin(3 * w)])), "timestep frequencies")


def test_patchify():
    cfg = ref.normalize_config({"model": {"image_size": 8, "patch": 4},
                                "encoder": {"width": 32, "depth": 0}})
    enc = ref.Encoder(cfg).double()
    with torch.no_grad():
        for p in enc.parameters():
            p.zero_()
        enc.norm.weight.fill_(1.0)
    # with a projection that reads one input column, token (n, sy, sx) must see pixel
    # (sy P + py, sx P + px, c) at column (py P + px) 3 + c
    img = torch.randn(1, 2, 8, 8, 3, dtype=torch.float64)
    col = (1 * 4 + 2) * 3 + 1  # py = 1, px = 2, c = 1
    captured = {}
    def hook(module, inputs, output):
        captured["in"] = inputs[0]

    enc.patch_embed.proj.register_forward_hook(hook)
    enc(img)
    patches = captured["in"].reshape(2, 4, 48)
    n, sy, sx = 1, 1, 0
    check(float(patches[n, sy * 2 + sx, col]) == float(img[0, n, sy * 4 + 1, sx * 4 + 2, 1]),
          "patchify order")


def expected_shapes(cfg):
    e, tp, s, d = cfg["encoder"], cfg["triplane"], cfg["sdf"], cfg["denoiser"]
    we, wh, wd, c = e["width"], tp["width"], d["width"], tp["channels"]
    cf = c if s["reduce"] == "sum" else 3 * c
    p = cfg["model"]["patch"]
    ci = e["conv_stem"] or 3
    out = {
        "encoder.patch_embed.proj.weight": [we, ci * p * p],
        "encoder.view_embed.weight": [2, we],
        "encoder.blocks.0.attn.qkv.weight": [3 * we, we],
        "encoder.blocks.0.mlp.fc1.weight": [e["mlp_ratio"] * we, we],
        "encoder.norm.weight": [we],
        "triplane.queries": [3 * tp["query_res"] ** 2, wh],
        "triplane.cross.0.norm_q.weight": [wh],
        "triplane.cross.0.norm_kv.weight": [we],
        "triplane.cross.0.attn.q.weight": [wh, wh],
        "triplane.cross.0.attn.kv.weight": [2 * wh, we],
        "triplane.blocks.0.attn.proj.weight": [wh, wh],
        "triplane.out.weight": [c, wh],
        "sdf.layers.0.weight": [s["hidden"], cf],
        "sdf.layers.1.weight": [s["hidden"], s["hidden"]],
        "sdf.out.weight": [1, s["hidden"]],
        "denoiser.input.weight": [wd, 10 + we + cf],
        "denoiser.t_embed.fc1.weight": [wd, wd],
        "denoiser.t_embed.fc2.weight": [wd, wd],
        "denoiser.blocks.0.adaLN.weight": [6 * wd, wd],
        "denoiser.blocks.1.attn.qkv.bias": [3 * wd],
        "denoiser.final.adaLN.weight": [2 * wd, wd],
        "denoiser.final.linear.weight": [7, wd],
    }
    if e["conv_stem"]:
        out["encoder.stem.weight"] = [e["conv_stem"], 3, 3, 3]
        out["encoder.stem.bias"] = [e["conv_stem"]]
    return out


def test_names_and_config(tmp):
    cfg = copy.deepcopy(mk.TINY_CONFIG)
    cfg["encoder"]["conv_stem"] = 5
    cfg["sdf"]["reduce"] = "concat"
    cfg = ref.normalize_config(cfg)
    sd = ref.GCRayNet(cfg).state_dict()
    for name, shape in expected_shapes(cfg).items():
        check(name in sd and list(sd[name].shape) == shape, f"checkpoint name {name} {shape}")
    check(not any("denoiser.blocks.0.norm" in k or "final.norm" in k for k in sd),
          "DiT norms have no parameters")
    check(not any("pos" in k for k in sd), "no positional parameter")

    path = os.path.join(tmp, "c.toml")
    with open(path, "w") as f:
        f.write('[model]\nname = "t"\n[triplane]\nbound = 1.25\n[denoiser]\nprediction = "eps"\n')
    c = ref.load_config(path)
    check(c["triplane"]["bound"] == 1.25 and c["denoiser"]["prediction"] == "eps"
          and c["encoder"]["width"] == 128 and c["diffusion"]["steps"] == 100, "TOML config")
    check(c["diffusion"]["beta_start"] == float(np.float32(1e-4)), "config floats rounded to f32")
    check(ref.load_config(ref.config_to_json(c)) == c, "config JSON round trip")
    for bad in ({"encoder": {"widht": 32}}, {"foo": {}}, {"encoder": {"width": 48}},
                {"sdf": {"reduce": "max"}}, {"encoder": {"depth": 1.5}}):
        try:
            ref.normalize_config(bad)
            check(False, f"bad config accepted: {bad}")
        except ValueError:
            pass


def test_switches(tmp):
    w, b = os.path.join(tmp, "sw.st"), os.path.join(tmp, "swb.st")
    base = copy.deepcopy(mk.TINY_CONFIG)

    cfg = copy.deepcopy(base)
    cfg["denoiser"]["sdf_condition"] = False
    mk.make_case(cfg, w, b)
    model, cfg = ref.load_checkpoint(w)
    batch = ref.load_batch(b)
    res = ref.forward_losses(model, batch, cfg)
    check(float(res["cond_sdf"].abs().max()) == 0 and float(res["cond_feat"].abs().max()) == 0,
          "sdf_condition = false gives zeros")

    # only L_diff: with detach_condition the SDF decoder gets no gradient, without it does
    for detach in (False, True):
        cfg = copy.deepcopy(base)
        cfg["denoiser"]["detach_condition"] = detach
        cfg["loss"].update(lambda_sdf=0.0, lambda_eik=0.0, lambda_surf=0.0)
        mk.make_case(cfg, w, b)
        model, cfg = ref.load_checkpoint(w)
        grads = check_model.reference_results(model, ref.load_batch(b), cfg)
        gsdf = max(float(grads[k].abs().max()) for k in grads if k.startswith("grad.sdf."))
        check((gsdf == 0) == detach, f"detach_condition = {detach}: sdf grad max {gsdf:g}")

    mk.make_case(copy.deepcopy(base), w, b)
    model, cfg = ref.load_checkpoint(w)
    batch = ref.load_batch(b)
    batch["fg"] = np.zeros_like(batch["fg"])
    res = ref.forward_losses(model, batch, cfg)
    check(float(res["loss.surf"]) == 0.0, "sum(fg) = 0 gives L_surf = 0")


VARIANTS = {
    "tiny x0": {},
    "eps concat stem": {"denoiser": {"prediction": "eps"}, "sdf": {"reduce": "concat", "layers": 3},
                        "encoder": {"conv_stem": 4}},
    "no condition": {"denoiser": {"sdf_condition": False}, "triplane": {"cross_blocks": 2}},
    "detach, R == Rq": {"denoiser": {"detach_condition": True},
                        "triplane": {"query_res": 4, "resolution": 4}},
}


def test_roundtrip(tmp):
    w, b, g = (os.path.join(tmp, n) for n in ("w.st", "b.st", "g.st"))
    worst = {}
    for label, patch in VARIANTS.items():
        cfg = copy.deepcopy(mk.TINY_CONFIG)
        for table, values in patch.items():
            cfg[table].update(values)
        mk.make_case(cfg, w, b, scenes=2, views=3, gcray_path=g, seed=7)
        rc = check_model.run(w, b, g, tol=1e-4, report=os.path.join(tmp, "r.json"), quiet=True)
        import json
        with open(os.path.join(tmp, "r.json")) as f:
            rep = json.load(f)
        worst[label] = (rep["tensors"][0]["name"], rep["tensors"][0]["error"])
        check(rc == 0, f"float32 self-consistency of '{label}' (worst {worst[label]})")
        print(f"  {label}: worst {worst[label][0]} {worst[label][1]:.2e}")

    # the default eik_step: larger but bounded float32 differences
    cfg = copy.deepcopy(mk.TINY_CONFIG)
    cfg["loss"]["eik_step"] = 0.01
    mk.make_case(cfg, w, b, gcray_path=g, seed=7)
    rc = check_model.run(w, b, g, tol=1e-3, quiet=True)
    check(rc == 0, "float32 self-consistency with eik_step 0.01 at tol 1e-3")

    # failures: a perturbed intermediate, loss and gradient; a missing and an extra name
    mk.make_case(copy.deepcopy(mk.TINY_CONFIG), w, b, gcray_path=g, seed=7)
    good, _ = st_minimal.read(g)
    for name in ("planes", "loss.surf", "grad.denoiser.blocks.1.adaLN.weight", "cond_feat"):
        bad = dict(good)
        x = bad[name].copy().reshape(-1)
        x[x.size // 2] += 1e-3 * max(float(np.abs(x).max()), 1e-12)
        bad[name] = x.reshape(good[name].shape)
        st_minimal.write(g, bad)
        check(check_model.run(w, b, g, quiet=True) == 1, f"perturbed {name} must fail")
    bad = dict(good)
    del bad["grad.sdf.out.bias"]
    st_minimal.write(g, bad)
    check(check_model.run(w, b, g, quiet=True) == 1, "missing gradient must fail")
    bad = dict(good)
    bad["loss.extra"] = np.zeros((), np.float32)
    st_minimal.write(g, bad)
    check(check_model.run(w, b, g, quiet=True) == 1, "extra name must fail")
    bad = {k: v for k, v in good.items() if k not in ref.OPTIONAL_RESULTS}
    bad["loss.total"] = bad["loss.total"].reshape(1)
    st_minimal.write(g, bad)
    check(check_model.run(w, b, g, quiet=True) == 0, "optional results may be absent; [1] losses")

    # the command line
    st_minimal.write(g, good)
    cmd = [sys.executable, os.path.join(HERE, "check_model.py"), "--weights", w, "--batch", b,
           "--gcray", g]
    check(subprocess.run(cmd, stdout=subprocess.DEVNULL).returncode == 0, "check_model.py exits 0")
    mk.main(["--weights", w, "--batch", b, "--gcray", g, "--perturb", "out"])
    check(subprocess.run(cmd, stdout=subprocess.DEVNULL).returncode == 1, "check_model.py exits 1")


def test_sample(tmp):
    cfg = copy.deepcopy(mk.TINY_CONFIG)
    cfg["diffusion"]["steps"] = 4
    w, b = os.path.join(tmp, "s.st"), os.path.join(tmp, "sb.st")
    mk.make_case(cfg, w, b)
    model, cfg = ref.load_checkpoint(w, dtype=torch.float32)
    batch = ref.load_batch(b)
    rays, planes = ref.sample(model, torch.from_numpy(batch["images"]),
                              generator=torch.Generator().manual_seed(0))
    m = batch["rays"].shape[1] * batch["rays"].shape[2]
    check(tuple(rays.shape) == (2, m, 7) and bool(torch.isfinite(rays).all()), "sample shape")
    vn = rays[..., :3].norm(dim=-1)
    check(float((vn - 1).abs().max()) < 1e-5, "sampled directions are unit")
    check(float((rays[..., :3] * rays[..., 3:6]).sum(-1).abs().max()) < 1e-4,
          "sampled moments orthogonal")


def main():
    with tempfile.TemporaryDirectory() as tmp:
        for test in (test_pieces, test_patchify, lambda: test_names_and_config(tmp),
                     lambda: test_switches(tmp), lambda: test_roundtrip(tmp),
                     lambda: test_sample(tmp)):
            try:
                test()
            except Exception:  # a crash is a failure of that test, the others still run
                traceback.print_exc()
                FAILURES.append("exception")
    if FAILURES:
        print(f"{len(FAILURES)} failure(s)")
        return 1
    print("all reference self-tests passed")
    return 0


if __name__ == "__main__":
    sys.exit(main())
