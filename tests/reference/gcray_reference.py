"""The independent PyTorch reference of the gcray GCRayDiffusion network.

Written from docs/model.md alone (not from the C++ model), so that the C++/OpenCL model can be
checked against it number for number (check_model.py) and timed against it (bench_torch.py).

* `load_config(path_or_dict)`: the config (tables model, encoder, triplane, sdf, denoiser,
  diffusion, loss; every key optional, defaults as model/net/config.hpp) from a TOML file, a JSON
  string or a dict; floats are rounded to float32 as gcray holds them.
* `GCRayNet(cfg)`: the network; its `state_dict()` names and shapes are the checkpoint names of
  docs/model.md. Runs in whatever dtype it is cast to (`.double()` for comparisons).
* `Schedule(cfg)`: the DDPM tables (computed in float64, rounded to float32 like gcray's).
* `forward_losses(model, batch, cfg)`: one training forward pass; returns every intermediate
  (`F_I`, `planes`, `cond_sdf`, `cond_feat`, `out`, `R0_hat`, ...) and the losses (`loss.*`).
* `sample(model, images, ...)`: DDPM ancestral sampling (inference), used by the benchmark.
* `load_checkpoint` / `save_checkpoint` / `load_batch` / `save_batch`: safetensors files.

Every layer is written out by hand (LayerNorm, GELU, attention, softplus, the sin-cos tables,
the bilinear triplane gather and the align-corners plane resampling) so that its conventions
are explicit; `nn.Linear`, `nn.Embedding` and `nn.Conv2d` only hold parameters with the
PyTorch layouts the spec names.
"""

import copy
import json
import math
import os
import sys

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import st_minimal  # noqa: E402

HEAD_DIM = 32

# ---------------------------------------------------------------------------------------------
# Config

DEFAULT_CONFIG = {
    "model": {"name": "default", "image_size": 64, "patch": 8, "max_views": 8},
    "encoder": {"width": 128, "depth": 4, "mlp_ratio": 4, "conv_stem": 0},
    "triplane": {"width": 128, "query_res": 8, "cross_blocks": 1, "self_blocks": 2,
                 "mlp_ratio": 4, "channels": 16, "resolution": 32, "bound": 1.5},
    "sdf": {"hidden": 64, "layers": 2, "beta": 100.0, "reduce": "sum"},
    "denoiser": {"width": 128, "depth": 4, "mlp_ratio": 4, "prediction": "x0",
                 "sdf_condition": True, "detach_condition": False},
    "diffusion": {"steps": 100, "beta_start": 1e-4, "beta_end": 0.2},
    "loss": {"lambda_sdf": 1.0, "lambda_eik": 0.1, "lambda_surf": 0.1, "eik_step": 0.01},
}


def _f32(x):
    """x rounded to the nearest float32, as a Python float (gcray holds these as float)."""
    return float(np.float32(x))


def normalize_config(raw, source="config"):
    """A complete, checked copy of a config dict: defaults filled in, floats rounded to f32.

    Unknown tables or keys, wrong types and unsupported values raise ValueError."""
    cfg = copy.deepcopy(DEFAULT_CONFIG)
    for table, values in raw.items():
        if table not in cfg:
            raise ValueError(f"{source}: unknown table [{table}]")
        if not isinstance(values, dict):
            raise ValueError(f"{source}: [{table}] is not a table")
        for key, value in values.items():
            if key not in cfg[table]:
                raise ValueError(f"{source}: unknown key {table}.{key}")
            default = cfg[table][key]
            where = f"{source}: {table}.{key}"
            if isinstance(default, bool):
                if not isinstance(value, bool):
                    raise ValueError(f"{where} must be a boolean")
            elif isinstance(default, int):
                if isinstance(value, bool) or not isinstance(value, int):
                    raise ValueError(f"{where} must be an integer")
            elif isinstance(default, float):
                if isinstance(value, bool) or not isinstance(value, (int, float)):
                    raise ValueError(f"{where} must be a number")
                value = float(value)
            elif isinstance(default, str):
                if not isinstance(value, str):
                    raise ValueError(f"{where} must be a string")
            cfg[table][key] = value
    for table in cfg:
        for key, value in cfg[table].items():
            if isinstance(value, float):
                cfg[table][key] = _f32(value)
    _validate(cfg, source)
    return cfg


def _validate(cfg, source):
    def need(ok, what):
        if not ok:
            raise ValueError(f"{source}: {what}")

    m, e, tp, s, d, df = (cfg[k] for k in ("model", "encoder", "triplane", "sdf", "denoiser",
                                           "diffusion"))
    need(m["patch"] >= 1 and m["image_size"] % m["patch"] == 0,
         "model.image_size must be a positive multiple of model.patch")
    need(m["max_views"] >= 1, "model.max_views must be >= 1")
    for table, c in (("encoder", e), ("triplane", tp), ("denoiser", d)):
        need(c["width"] > 0 and c["width"] % HEAD_DIM == 0, f"{table}.width must be a multiple of 32")
        need(c["mlp_ratio"] >= 1, f"{table}.mlp_ratio must be >= 1")
    need(e["width"] % 4 == 0, "encoder.width must be a multiple of 4")
    need(e["depth"] >= 0 and e["conv_stem"] >= 0, "encoder.depth and conv_stem must be >= 0")
    need(tp["query_res"] >= 1 and tp["resolution"] >= max(2, tp["query_res"]),
         "triplane.resolution must be >= max(2, query_res)")
    need(tp["channels"] >= 1 and tp["bound"] > 0, "triplane.channels and bound must be positive")
    need(tp["cross_blocks"] >= 0 and tp["self_blocks"] >= 0, "triplane block counts must be >= 0")
    need(s["hidden"] >= 1 and s["layers"] >= 1 and s["beta"] > 0, "sdf sizes must be positive")
    need(s["reduce"] in ("sum", "concat"), "sdf.reduce must be \"sum\" or \"concat\"")
    need(d["prediction"] in ("x0", "eps"), "denoiser.prediction must be \"x0\" or \"eps\"")
    need(d["depth"] >= 0, "denoiser.depth must be >= 0")
    need(df["steps"] >= 1, "diffusion.steps must be >= 1")


def load_config(src):
    """A config from a dict, a JSON string, or a .toml / .json file path."""
    if isinstance(src, dict):
        return normalize_config(src)
    if isinstance(src, str) and src.lstrip().startswith("{"):
        return normalize_config(json.loads(src), "config JSON")
    path = str(src)
    with open(path, "r", encoding="utf-8") as f:
        text = f.read()
    if path.endswith(".json"):
        return normalize_config(json.loads(text), path)
    import toml
    return normalize_config(toml.loads(text), path)


def config_to_json(cfg):
    return json.dumps(cfg, sort_keys=True)


def cond_channels(cfg):
    """Cf: the width of a triplane lookup."""
    c = cfg["triplane"]["channels"]
    return c if cfg["sdf"]["reduce"] == "sum" else 3 * c


# ---------------------------------------------------------------------------------------------
# Elementary functions

def gelu_tanh(x):
    return 0.5 * x * (1.0 + torch.tanh(math.sqrt(2.0 / math.pi) * (x + 0.044715 * x * x * x)))


def silu(x):
    return x * torch.sigmoid(x)


def softplus_beta(z, beta, threshold=20.0):
    """log(1 + exp(beta z)) / beta, the identity where beta z > threshold (PyTorch's softplus)."""
    bz = beta * z
    safe = torch.clamp(bz, max=threshold)  # keeps exp() finite in the unused branch
    return torch.where(bz > threshold, z, torch.log1p(torch.exp(safe)) / beta)


def attention(q, k, v):
    """q [Bt, Sq, C], k and v [Bt, Sk, C]; heads are consecutive 32-column blocks."""
    bt, sq, c = q.shape
    sk = k.shape[1]
    h = c // HEAD_DIM
    q = q.reshape(bt, sq, h, HEAD_DIM).transpose(1, 2)
    k = k.reshape(bt, sk, h, HEAD_DIM).transpose(1, 2)
    v = v.reshape(bt, sk, h, HEAD_DIM).transpose(1, 2)
    scores = torch.matmul(q, k.transpose(-1, -2)) / math.sqrt(HEAD_DIM)
    p = torch.softmax(scores, dim=-1)
    o = torch.matmul(p, v)  # [Bt, h, Sq, 32]
    return o.transpose(1, 2).reshape(bt, sq, c)


# ---------------------------------------------------------------------------------------------
# Layers

class LayerNorm(nn.Module):
    """LayerNorm over the last axis, biased variance, eps 1e-5; affine unless affine=False."""

    def __init__(self, c, affine=True):
        super().__init__()
        self.eps = 1e-5
        if affine:
            self.weight = nn.Parameter(torch.ones(c))
            self.bias = nn.Parameter(torch.zeros(c))
        else:
            self.weight = None
            self.bias = None

    def forward(self, x):
        mean = x.mean(dim=-1, keepdim=True)
        xc = x - mean
        var = (xc * xc).mean(dim=-1, keepdim=True)
        y = xc / torch.sqrt(var + self.eps)
        if self.weight is not None:
            y = y * self.weight + self.bias
        return y


class SelfAttention(nn.Module):
    def __init__(self, c):
        super().__init__()
        self.c = c
        self.qkv = nn.Linear(c, 3 * c)
        self.proj = nn.Linear(c, c)

    def forward(self, x):
        qkv = self.qkv(x)
        c = self.c
        return self.proj(attention(qkv[..., :c], qkv[..., c:2 * c], qkv[..., 2 * c:]))


class CrossAttention(nn.Module):
    def __init__(self, cq, ckv):
        super().__init__()
        self.cq = cq
        self.q = nn.Linear(cq, cq)
        self.kv = nn.Linear(ckv, 2 * cq)
        self.proj = nn.Linear(cq, cq)

    def forward(self, x, ctx):
        q = self.q(x)
        kv = self.kv(ctx)
        return self.proj(attention(q, kv[..., :self.cq], kv[..., self.cq:]))


class Mlp(nn.Module):
    def __init__(self, c, hidden):
        super().__init__()
        self.fc1 = nn.Linear(c, hidden)
        self.fc2 = nn.Linear(hidden, c)

    def forward(self, x):
        return self.fc2(gelu_tanh(self.fc1(x)))


class Block(nn.Module):
    """Pre-LN transformer block."""

    def __init__(self, c, mlp_ratio):
        super().__init__()
        self.norm1 = LayerNorm(c)
        self.attn = SelfAttention(c)
        self.norm2 = LayerNorm(c)
        self.mlp = Mlp(c, mlp_ratio * c)

    def forward(self, x):
        x = x + self.attn(self.norm1(x))
        return x + self.mlp(self.norm2(x))


class CrossBlock(nn.Module):
    def __init__(self, cq, ckv, mlp_ratio):
        super().__init__()
        self.norm_q = LayerNorm(cq)
        self.norm_kv = LayerNorm(ckv)
        self.attn = CrossAttention(cq, ckv)
        self.norm2 = LayerNorm(cq)
        self.mlp = Mlp(cq, mlp_ratio * cq)

    def forward(self, x, ctx):
        x = x + self.attn(self.norm_q(x), self.norm_kv(ctx))
        return x + self.mlp(self.norm2(x))


class DiTBlock(nn.Module):
    """adaLN-Zero block; c is SiLU(temb) [B, C], x [B, S, C]."""

    def __init__(self, c, mlp_ratio):
        super().__init__()
        self.c = c
        self.norm1 = LayerNorm(c, affine=False)
        self.attn = SelfAttention(c)
        self.norm2 = LayerNorm(c, affine=False)
        self.mlp = Mlp(c, mlp_ratio * c)
        self.adaLN = nn.Linear(c, 6 * c)

    def forward(self, x, cond):
        mod = self.adaLN(cond).unsqueeze(1)  # [B, 1, 6C]
        shift1, scale1, gate1, shift2, scale2, gate2 = (
            mod[..., i * self.c:(i + 1) * self.c] for i in range(6))
        x = x + gate1 * self.attn(self.norm1(x) * (1 + scale1) + shift1)
        return x + gate2 * self.mlp(self.norm2(x) * (1 + scale2) + shift2)


# ---------------------------------------------------------------------------------------------
# Fixed tables

def sincos_2d(width, side, dtype):
    """MAE's 2-D sin-cos positions [side^2, width]: token l = (sy, sx) row-major,
    [sin(sx w), cos(sx w), sin(sy w), cos(sy w)], w_k = 1 / 10000^(k / q), q = width / 4."""
    q = width // 4
    k = torch.arange(q, dtype=torch.float64)
    omega = 1.0 / torch.pow(torch.tensor(10000.0, dtype=torch.float64), k / q)
    sy, sx = torch.meshgrid(torch.arange(side, dtype=torch.float64),
                            torch.arange(side, dtype=torch.float64), indexing="ij")
    ax = sx.reshape(-1, 1) * omega
    ay = sy.reshape(-1, 1) * omega
    return torch.cat([torch.sin(ax), torch.cos(ax), torch.sin(ay), torch.cos(ay)], dim=1).to(dtype)


def timestep_freq(t, width, dtype):
    """DiT's frequency embedding [B, width]: [cos(t w_0..w_{h-1}), sin(t w_0..w_{h-1})],
    h = width / 2, w_k = exp(-ln(10000) k / h)."""
    h = width // 2
    k = torch.arange(h, dtype=torch.float64)
    w = torch.exp(-math.log(10000.0) * k / h)
    a = t.to(torch.float64).reshape(-1, 1) * w
    return torch.cat([torch.cos(a), torch.sin(a)], dim=1).to(dtype)


def patch_ndc(side, dtype):
    """[side^2, 2]: ((sx + 0.5) / S * 2 - 1, (sy + 0.5) / S * 2 - 1) of each patch, row-major."""
    sy, sx = torch.meshgrid(torch.arange(side, dtype=torch.float64),
                            torch.arange(side, dtype=torch.float64), indexing="ij")
    x = (sx.reshape(-1) + 0.5) / side * 2 - 1
    y = (sy.reshape(-1) + 0.5) / side * 2 - 1
    return torch.stack([x, y], dim=1).to(dtype)


def align_corners_matrix(n_out, n_in, dtype):
    """[n_out, n_in] linear-interpolation weights: output j samples input coordinate
    j (n_in - 1) / (n_out - 1) (bilinear with aligned corners, one axis)."""
    w = torch.zeros(n_out, n_in, dtype=torch.float64)
    for j in range(n_out):
        c = j * (n_in - 1) / (n_out - 1) if n_out > 1 else 0.0
        i0 = min(int(math.floor(c)), n_in - 1)
        i1 = min(i0 + 1, n_in - 1)
        f = c - i0
        w[j, i0] += 1.0 - f
        w[j, i1] += f
    return w.to(dtype)


# ---------------------------------------------------------------------------------------------
# The network

class PatchEmbed(nn.Module):
    def __init__(self, fan_in, width):
        super().__init__()
        self.proj = nn.Linear(fan_in, width)


class Encoder(nn.Module):
    def __init__(self, cfg):
        super().__init__()
        m, e = cfg["model"], cfg["encoder"]
        self.patch = m["patch"]
        self.width = e["width"]
        self.stem = nn.Conv2d(3, e["conv_stem"], 3, padding=1) if e["conv_stem"] > 0 else None
        ci = e["conv_stem"] if e["conv_stem"] > 0 else 3
        self.patch_embed = PatchEmbed(ci * self.patch * self.patch, self.width)
        self.view_embed = nn.Embedding(2, self.width)
        self.blocks = nn.ModuleList([Block(self.width, e["mlp_ratio"]) for _ in range(e["depth"])])
        self.norm = LayerNorm(self.width)

    def forward(self, images):
        """images [B, N, I, I, 3] in [-1, 1] -> F_I [B, N S^2, We]."""
        b, n, i, _, _ = images.shape
        p = self.patch
        s = i // p
        x = images.reshape(b * n, i, i, 3)
        if self.stem is not None:
            x = gelu_tanh(self.stem(x.permute(0, 3, 1, 2))).permute(0, 2, 3, 1)
        ci = x.shape[-1]
        # token (sy, sx) row-major; inside a token (py, px, c) row-major
        x = x.reshape(b * n, s, p, s, p, ci).permute(0, 1, 3, 2, 4, 5).reshape(b * n, s * s, p * p * ci)
        x = self.patch_embed.proj(x)
        x = x + sincos_2d(self.width, s, x.dtype).unsqueeze(0)
        view_index = torch.zeros(n, dtype=torch.long, device=x.device)
        view_index[0] = 1  # view 0 (the frame-defining view) gets row 1
        x = x.reshape(b, n, s * s, self.width) + self.view_embed.weight[view_index].reshape(1, n, 1, -1)
        x = x.reshape(b * n, s * s, self.width)
        for blk in self.blocks:
            x = blk(x)
        return self.norm(x).reshape(b, n * s * s, self.width)


class TriplaneHead(nn.Module):
    def __init__(self, cfg):
        super().__init__()
        e, tp = cfg["encoder"], cfg["triplane"]
        self.rq = tp["query_res"]
        self.r = tp["resolution"]
        self.channels = tp["channels"]
        wh = tp["width"]
        self.queries = nn.Parameter(torch.zeros(3 * self.rq * self.rq, wh))
        self.cross = nn.ModuleList([CrossBlock(wh, e["width"], tp["mlp_ratio"])
                                    for _ in range(tp["cross_blocks"])])
        self.blocks = nn.ModuleList([Block(wh, tp["mlp_ratio"]) for _ in range(tp["self_blocks"])])
        self.norm = LayerNorm(wh)
        self.out = nn.Linear(wh, self.channels)

    def forward(self, f_i):
        """F_I [B, M, We] -> (planes_q [B, 3, Rq, Rq, C], planes [B, 3, R, R, C])."""
        b = f_i.shape[0]
        x = self.queries.unsqueeze(0).expand(b, -1, -1)
        for blk in self.cross:
            x = blk(x, f_i)
        for blk in self.blocks:
            x = blk(x)
        planes_q = self.out(self.norm(x)).reshape(b, 3, self.rq, self.rq, self.channels)
        w = align_corners_matrix(self.r, self.rq, planes_q.dtype).to(planes_q.device)
        # separable bilinear: rows with w, then columns with w
        planes = torch.einsum("ri,bpijc,sj->bprsc", w, planes_q, w)
        return planes_q, planes


def triplane_lookup(planes, points, bound, reduce):
    """Bilinear lookup of points [B, K, 3] in planes [B, 3, R, R, C] -> [B, K, Cf].

    Plane 0 = xy, 1 = xz, 2 = yz; for plane (a, b) the texel is [row = b][col = a];
    u = (a / bound + 1) / 2 (R - 1), clamped to [0, R - 1]."""
    b, _, r, _, c = planes.shape
    k = points.shape[1]
    axes = ((0, 1), (0, 2), (1, 2))
    feats = []
    for p, (ia, ib) in enumerate(axes):
        u = torch.clamp((points[..., ia] / bound + 1) / 2 * (r - 1), 0, r - 1)  # column
        v = torch.clamp((points[..., ib] / bound + 1) / 2 * (r - 1), 0, r - 1)  # row
        c0 = torch.floor(u).detach().long().clamp(0, r - 1)
        r0 = torch.floor(v).detach().long().clamp(0, r - 1)
        c1 = (c0 + 1).clamp(max=r - 1)
        r1 = (r0 + 1).clamp(max=r - 1)
        fu = (u - c0.to(u.dtype)).unsqueeze(-1)
        fv = (v - r0.to(v.dtype)).unsqueeze(-1)
        tex = planes[:, p].reshape(b, r * r, c)

        def at(row, col):
            idx = (row * r + col).unsqueeze(-1).expand(b, k, c)
            return torch.gather(tex, 1, idx)

        top = (1 - fu) * at(r0, c0) + fu * at(r0, c1)
        bottom = (1 - fu) * at(r1, c0) + fu * at(r1, c1)
        feats.append((1 - fv) * top + fv * bottom)
    if reduce == "sum":
        return feats[0] + feats[1] + feats[2]
    return torch.cat(feats, dim=-1)


class SdfDecoder(nn.Module):
    def __init__(self, cfg):
        super().__init__()
        s = cfg["sdf"]
        cf = cond_channels(cfg)
        self.beta = s["beta"]
        self.layers = nn.ModuleList([nn.Linear(cf if i == 0 else s["hidden"], s["hidden"])
                                     for i in range(s["layers"])])
        self.out = nn.Linear(s["hidden"], 1)

    def forward(self, f):
        """f [..., Cf] -> [...]."""
        h = f
        for layer in self.layers:
            h = softplus_beta(layer(h), self.beta)
        return self.out(h)[..., 0]


class TimestepEmbed(nn.Module):
    def __init__(self, width):
        super().__init__()
        self.width = width
        self.fc1 = nn.Linear(width, width)
        self.fc2 = nn.Linear(width, width)

    def forward(self, t, dtype):
        return self.fc2(silu(self.fc1(timestep_freq(t, self.width, dtype).to(self.fc1.weight.device))))


class FinalLayer(nn.Module):
    def __init__(self, width):
        super().__init__()
        self.width = width
        self.norm = LayerNorm(width, affine=False)
        self.adaLN = nn.Linear(width, 2 * width)
        self.linear = nn.Linear(width, 7)

    def forward(self, x, cond):
        mod = self.adaLN(cond).unsqueeze(1)
        shift, scale = mod[..., :self.width], mod[..., self.width:]
        return self.linear(self.norm(x) * (1 + scale) + shift)


class Denoiser(nn.Module):
    def __init__(self, cfg):
        super().__init__()
        d = cfg["denoiser"]
        self.width = d["width"]
        din = 10 + cfg["encoder"]["width"] + cond_channels(cfg)
        self.input = nn.Linear(din, self.width)
        self.t_embed = TimestepEmbed(self.width)
        self.blocks = nn.ModuleList([DiTBlock(self.width, d["mlp_ratio"]) for _ in range(d["depth"])])
        self.final = FinalLayer(self.width)

    def forward(self, r_t, f_i, s_e, f_e, t, ndc):
        """r_t [B, M, 7], f_i [B, M, We], s_e [B, M], f_e [B, M, Cf], t [B], ndc [M, 2] -> [B, M, 7]."""
        b, m, _ = r_t.shape
        u = torch.cat([r_t, f_i, s_e.unsqueeze(-1), f_e, ndc.unsqueeze(0).expand(b, m, 2)], dim=-1)
        x = self.input(u)
        cond = silu(self.t_embed(t, x.dtype))
        for blk in self.blocks:
            x = blk(x, cond)
        return self.final(x, cond)


class GCRayNet(nn.Module):
    def __init__(self, cfg):
        super().__init__()
        self.cfg = normalize_config(cfg)
        self.encoder = Encoder(self.cfg)
        self.triplane = TriplaneHead(self.cfg)
        self.sdf = SdfDecoder(self.cfg)
        self.denoiser = Denoiser(self.cfg)

    def lookup(self, planes, points):
        tp = self.cfg["triplane"]
        return triplane_lookup(planes, points, tp["bound"], self.cfg["sdf"]["reduce"])

    def f_theta(self, planes, points):
        """(F_theta(points) [B, K], lookup(points) [B, K, Cf])."""
        f = self.lookup(planes, points)
        return self.sdf(f), f


def endpoints(rays):
    """e = v x m + d v of rays [..., 7] (v, m as given, not normalised) -> [..., 3]."""
    v, m, d = rays[..., 0:3], rays[..., 3:6], rays[..., 6:7]
    return torch.cross(v, m, dim=-1) + d * v


# ---------------------------------------------------------------------------------------------
# Diffusion

class Schedule:
    """Linear-beta DDPM tables: computed in float64, stored as float32 (gcray's tables), handed
    out in the working dtype."""

    def __init__(self, cfg):
        df = cfg["diffusion"]
        t_steps = df["steps"]
        t = np.arange(t_steps, dtype=np.float64)
        denom = max(t_steps - 1, 1)
        beta = df["beta_start"] + (df["beta_end"] - df["beta_start"]) * t / denom
        alpha = 1.0 - beta
        abar = np.cumprod(alpha)
        abar_prev = np.concatenate([[1.0], abar[:-1]])
        self.steps = t_steps
        f32 = lambda a: torch.from_numpy(np.asarray(a, dtype=np.float64).astype(np.float32))
        self.beta = f32(beta)
        self.abar = f32(abar)
        self.sqrt_abar = f32(np.sqrt(abar))
        self.sqrt_one_minus_abar = f32(np.sqrt(1.0 - abar))
        # q(R_{t-1} | R_t, R_0): mean = c0 R_0 + ct R_t, variance beta-tilde
        self.post_c0 = f32(np.sqrt(abar_prev) * beta / (1.0 - abar))
        self.post_ct = f32(np.sqrt(alpha) * (1.0 - abar_prev) / (1.0 - abar))
        self.post_var = f32(beta * (1.0 - abar_prev) / (1.0 - abar))

    def take(self, table, t, dtype, device=None):
        """table[t] for t [B] as [B, 1, 1] in dtype."""
        return table[t.long().cpu()].to(dtype=dtype, device=device).reshape(-1, 1, 1)


# ---------------------------------------------------------------------------------------------
# Training forward pass

BATCH_FLOAT_KEYS = ("images", "rays", "fg", "noise", "sdf_points", "sdf_values", "eik_points")
REQUIRED_RESULTS = ("F_I", "planes", "cond_sdf", "cond_feat", "out", "R0_hat",
                    "loss.diff", "loss.sdf", "loss.eik", "loss.surf", "loss.total")
OPTIONAL_RESULTS = ("planes_q", "R_t", "endpoints", "sdf_pred", "eik_grad", "surf_endpoints",
                    "surf_sdf")


def model_dtype(model):
    return next(model.parameters()).dtype


def prepare_batch(batch, dtype, device=None):
    """The batch as torch tensors: floats in dtype, t as int64."""
    out = {}
    for key in BATCH_FLOAT_KEYS:
        out[key] = torch.as_tensor(np.asarray(batch[key]) if not torch.is_tensor(batch[key])
                                   else batch[key]).to(dtype=dtype, device=device)
    t = batch["t"]
    out["t"] = (t if torch.is_tensor(t) else torch.as_tensor(np.asarray(t))).to(torch.long)
    return out


def forward_losses(model, batch, cfg=None, schedule=None):
    """One training forward pass of docs/model.md in the model's dtype.

    Returns a dict of tensors: the intermediates REQUIRED_RESULTS + OPTIONAL_RESULTS and the
    losses loss.diff, loss.sdf, loss.eik, loss.surf, loss.total (0-d)."""
    cfg = cfg or model.cfg
    dtype = model_dtype(model)
    device = next(model.parameters()).device
    schedule = schedule or Schedule(cfg)
    bt = prepare_batch(batch, dtype, device)
    images, t = bt["images"], bt["t"].to(device)
    b, n, i = images.shape[0], images.shape[1], images.shape[2]
    side = i // cfg["model"]["patch"]
    m = n * side * side
    cf = cond_channels(cfg)
    res = {}

    f_i = model.encoder(images)
    planes_q, planes = model.triplane(f_i)
    res["F_I"], res["planes_q"], res["planes"] = f_i, planes_q, planes

    r0 = bt["rays"].reshape(b, m, 7)
    eps = bt["noise"].reshape(b, m, 7)
    sa = schedule.take(schedule.sqrt_abar, t, dtype, device)
    s1a = schedule.take(schedule.sqrt_one_minus_abar, t, dtype, device)
    r_t = sa * r0 + s1a * eps
    e_t = endpoints(r_t)
    res["R_t"], res["endpoints"] = r_t, e_t

    d = cfg["denoiser"]
    if d["sdf_condition"]:
        s_e, f_e = model.f_theta(planes, e_t)
        if d["detach_condition"]:
            s_e, f_e = s_e.detach(), f_e.detach()
    else:
        s_e = torch.zeros(b, m, dtype=dtype, device=device)
        f_e = torch.zeros(b, m, cf, dtype=dtype, device=device)
    res["cond_sdf"], res["cond_feat"] = s_e, f_e

    ndc = patch_ndc(side, dtype).to(device).repeat(n, 1)  # [M, 2], token m = (n, l)
    out = model.denoiser(r_t, f_i, s_e, f_e, t, ndc)
    if d["prediction"] == "x0":
        r0_hat = out
        target = r0
    else:
        r0_hat = (r_t - s1a * out) / sa
        target = eps
    res["out"], res["R0_hat"] = out, r0_hat

    lcfg = cfg["loss"]
    loss_diff = ((out - target) ** 2).mean()

    sdf_pred, _ = model.f_theta(planes, bt["sdf_points"])
    res["sdf_pred"] = sdf_pred
    loss_sdf = (sdf_pred - bt["sdf_values"]).abs().mean()

    h = lcfg["eik_step"]
    x = bt["eik_points"]
    grads = []
    for k in range(3):
        step = torch.zeros(3, dtype=dtype, device=device)
        step[k] = h
        fp, _ = model.f_theta(planes, x + step)
        fm, _ = model.f_theta(planes, x - step)
        grads.append((fp - fm) / (2 * h))
    g = torch.stack(grads, dim=-1)
    res["eik_grad"] = g
    loss_eik = ((torch.sqrt((g * g).sum(dim=-1)) - 1) ** 2).mean()

    e_hat = endpoints(r0_hat)
    s_hat, _ = model.f_theta(planes, e_hat)
    res["surf_endpoints"], res["surf_sdf"] = e_hat, s_hat
    fg = bt["fg"].reshape(b, m)
    fg_sum = fg.sum()
    if float(fg_sum) > 0:
        loss_surf = (fg * s_hat.abs()).sum() / fg_sum
    else:
        loss_surf = (s_hat * 0).sum()  # 0, still connected to the graph

    total = (loss_diff + lcfg["lambda_sdf"] * loss_sdf + lcfg["lambda_eik"] * loss_eik
             + lcfg["lambda_surf"] * loss_surf)
    res["loss.diff"], res["loss.sdf"], res["loss.eik"] = loss_diff, loss_sdf, loss_eik
    res["loss.surf"], res["loss.total"] = loss_surf, total
    return res


# ---------------------------------------------------------------------------------------------
# Inference

def project_rays(r):
    """Directions renormalised, moments made orthogonal to them (DESIGN.md §5)."""
    v = r[..., 0:3]
    v = v / torch.sqrt((v * v).sum(dim=-1, keepdim=True)).clamp_min(1e-12)
    m = r[..., 3:6]
    m = m - (m * v).sum(dim=-1, keepdim=True) * v
    return torch.cat([v, m, r[..., 6:7]], dim=-1)


def denoise_step(model, r_t, t, f_i, planes, ndc, schedule):
    """Endpoint conditioning + the denoiser at step t [B]: returns (out, R0_hat)."""
    cfg = model.cfg
    dtype = r_t.dtype
    b, m, _ = r_t.shape
    if cfg["denoiser"]["sdf_condition"]:
        s_e, f_e = model.f_theta(planes, endpoints(r_t))
    else:
        s_e = r_t.new_zeros(b, m)
        f_e = r_t.new_zeros(b, m, cond_channels(cfg))
    out = model.denoiser(r_t, f_i, s_e, f_e, t, ndc)
    if cfg["denoiser"]["prediction"] == "x0":
        return out, out
    sa = schedule.take(schedule.sqrt_abar, t, dtype, r_t.device)
    s1a = schedule.take(schedule.sqrt_one_minus_abar, t, dtype, r_t.device)
    return out, (r_t - s1a * out) / sa


@torch.no_grad()
def sample(model, images, generator=None, schedule=None, project=True):
    """DDPM ancestral sampling of the rays of images [B, N, I, I, 3] (docs/model.md
    "Sampling"): the encoder and triplane once, then T reverse steps, each recomputing the
    endpoint conditioning; R0_hat is projected onto the ray manifold (unit v, m orthogonal to
    v) before it enters R_{t-1} ~ q(R_{t-1} | R_t, R0_hat) (mean, variance beta-tilde); the
    last step returns the projected R0_hat. Returns (rays [B, M, 7], planes)."""
    cfg = model.cfg
    schedule = schedule or Schedule(cfg)
    dtype = model_dtype(model)
    images = images.to(dtype)
    b, n, i = images.shape[:3]
    side = i // cfg["model"]["patch"]
    m = n * side * side
    f_i = model.encoder(images)
    _, planes = model.triplane(f_i)
    ndc = patch_ndc(side, dtype).repeat(n, 1)
    r = torch.randn(b, m, 7, generator=generator, dtype=dtype)
    for step in range(schedule.steps - 1, -1, -1):
        t = torch.full((b,), step, dtype=torch.long)
        _, r0_hat = denoise_step(model, r, t, f_i, planes, ndc, schedule)
        if project:
            r0_hat = project_rays(r0_hat)
        if step > 0:
            c0 = schedule.take(schedule.post_c0, t, dtype)
            ct = schedule.take(schedule.post_ct, t, dtype)
            sd = torch.sqrt(schedule.take(schedule.post_var, t, dtype))
            r = c0 * r0_hat + ct * r + sd * torch.randn(b, m, 7, generator=generator, dtype=dtype)
        else:
            r = r0_hat
    return r, planes


# ---------------------------------------------------------------------------------------------
# Files

def build_model(cfg):
    return GCRayNet(normalize_config(cfg))


def load_checkpoint(path, dtype=torch.float64):
    """(model, cfg) from a gcray safetensors checkpoint (config JSON in __metadata__["config"]).
    Every parameter must be present with its shape; unknown tensors under the network's
    prefixes (encoder., triplane., sdf., denoiser.) are errors, other tensors (optimiser
    state, say) are ignored."""
    tensors, meta = st_minimal.read(path)
    if "config" not in meta:
        raise ValueError(f"{path}: no __metadata__[\"config\"]")
    cfg = normalize_config(json.loads(meta["config"]), f"{path} config")
    model = GCRayNet(cfg)
    expected = model.state_dict()
    missing = sorted(set(expected) - set(tensors))
    prefixes = ("encoder.", "triplane.", "sdf.", "denoiser.")
    extra = sorted(k for k in set(tensors) - set(expected) if k.startswith(prefixes))
    if missing or extra:
        raise ValueError(f"{path}: missing tensors {missing}, unexpected tensors {extra}")
    state = {}
    for name, ref in expected.items():
        arr = tensors[name]
        if tuple(arr.shape) != tuple(ref.shape):
            raise ValueError(f"{path}: {name} has shape {list(arr.shape)}, expected {list(ref.shape)}")
        state[name] = torch.from_numpy(arr.astype(np.float64))
    model.load_state_dict(state, strict=True)
    return model.to(dtype), cfg


def save_checkpoint(model, path):
    tensors = {k: v.detach().cpu().to(torch.float32).numpy() for k, v in model.state_dict().items()}
    st_minimal.write(path, tensors, {"config": config_to_json(model.cfg)})


def load_batch(path):
    """A batch file: the inputs of docs/model.md as numpy arrays."""
    tensors, _ = st_minimal.read(path)
    needed = BATCH_FLOAT_KEYS + ("t",)
    missing = [k for k in needed if k not in tensors]
    if missing:
        raise ValueError(f"{path}: batch lacks {missing}")
    return {k: tensors[k] for k in needed}


def save_batch(batch, path):
    out = {k: np.asarray(batch[k], dtype=np.float32) for k in BATCH_FLOAT_KEYS}
    out["t"] = np.asarray(batch["t"], dtype=np.int32)
    st_minimal.write(path, out)
