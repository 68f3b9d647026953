"""Feature lifting: per-Gaussian CLIP (three levels) and DINO features from the 2D feature maps.

Learning-free (LUDVIG-style): ``f_g = sum_p w_gp F(p) / sum_p w_gp`` over all views and pixels,
with w_gp the alpha-blending weight of Gaussian g at pixel p. The render is linear in the
colours, so with colours = zeros that require grad, ``d sum(render * F) / d colors = sum_p w_gp F(p)``:
one render + backward per view gives the numerator, and a validity channel (1 where the 2D
feature exists) in the same render gives the denominator. All feature sets of a view share that
one render (their channels are concatenated), so the cost is about one render per view.

Preprocess features come in two layouts, both accepted: index maps ``seg_<level>`` (h, w) +
per-mask embeddings ``emb_<level>`` (M, Dc) (the lead's preprocess), or dense ``clip_<level>``
(h, w, Dc). With index maps the render carries one channel per mask (a one-hot map) and the
embeddings are applied afterwards (``sum_p w F(p) = sum_m emb_m sum_{p in m} w``): exact, and much
cheaper than 512 channels when a level has fewer masks than that. Index maps may be finer than the
feature maps by an integer factor r (``preprocess.mask_stride``): they are then lifted at their own
resolution, in a second render of the view at r times the feature size, so a part a pixel or two
wide keeps its own pixels instead of sharing a coarse pixel with what borders it (a 2 px band at the
masks' resolution is one mixed pixel at half of it). Their weight sums are divided by r^2, in
feature pixels like the dense sets'.

Optimisation-based (the LangSplat baseline): an autoencoder 512-256-128-64-32-3 (mirrored decoder)
is trained on the scene's 2D CLIP features; a 3-d latent per Gaussian per level is trained
through the rasteriser (geometry frozen) to render the encoded feature maps (L1). The three
levels are trained together as 9 channels of one render: the levels' losses are separable and
Adam is per-coordinate, so this equals three separate fields trained on the same view order.
DINO is lifted learning-free in that mode too (LangSplat has no DINO; the query needs it).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..cachefile import UNREADABLE
from ..errors import GautoaoError
from ..logs import get_logger
from ..progress import progress
from ..types import LEVELS, Intrinsics
from .config import LiftConfig
from .gaussians import GaussianModel, activated
from .views import camera_tensors, crop_view, view_boxes

log = get_logger(__name__)

#: Below this weight sum a Gaussian counts as unobserved (feature left at zero).
MIN_WEIGHT = 1e-6


@dataclass
class ViewFeatures:
    """One view's 2D features at the feature resolution (h, w).

    indexed: set -> (seg int (h r, w r) with -1 = none, emb float32 (M, D)), r = ``mask_factor``;
    dense: set -> float32 (h, w, D) with zeros where no feature. Set names: ``clip_<level>``, ``dino``.
    """

    indexed: dict[str, tuple[np.ndarray, np.ndarray]] = field(default_factory=dict)
    dense: dict[str, np.ndarray] = field(default_factory=dict)
    #: index-map pixels per feature pixel, per side (preprocess feature_stride / mask_stride)
    mask_factor: int = 1

    @property
    def size(self) -> tuple[int, int]:
        """(h, w) of the feature maps."""
        for d in self.dense.values():
            return d.shape[:2]
        for seg, _ in self.indexed.values():
            return seg.shape[0] // self.mask_factor, seg.shape[1] // self.mask_factor
        raise GautoaoError("a view with no features")

    def coverage(self, name: str, box: tuple[int, int, int, int] | None = None, *, at_masks: bool = False
                 ) -> np.ndarray:
        """(h, w, M + 1) float32 of an indexed set at the feature resolution, inside ``box`` (x0, y0,
        x1, y1 in feature pixels; default all): channel m = the share of the pixel that mask m
        covers, the last channel = the share any mask covers. at_masks: at the index maps' own
        resolution instead, (h r, w r, M + 1) of 0/1 (r = ``mask_factor``; ``box`` still in feature pixels)."""
        seg, emb = self.indexed[name]
        r = self.mask_factor
        h, w = self.size
        x0, y0, x1, y1 = box or (0, 0, w, h)
        seg = seg[y0 * r:y1 * r, x0 * r:x1 * r]
        m = emb.shape[0]
        onehot = np.zeros(seg.shape + (m + 1,), np.float32)
        yy, xx = np.nonzero(seg >= 0)
        onehot[yy, xx, seg[yy, xx]] = 1.0
        onehot[yy, xx, m] = 1.0
        if r > 1 and not at_masks:
            onehot = onehot.reshape(y1 - y0, r, x1 - x0, r, m + 1).mean((1, 3))
        return onehot

    def sets(self) -> list[str]:
        return list(self.indexed) + list(self.dense)

    def dim(self, name: str) -> int:
        return self.indexed[name][1].shape[1] if name in self.indexed else self.dense[name].shape[2]


def load_view_features(preprocess_dir: Path, name: str) -> ViewFeatures:
    """Read ``features/<name>.npz`` in either layout (see module docstring)."""
    path = Path(preprocess_dir) / "features" / f"{name}.npz"
    try:
        with np.load(path, allow_pickle=False) as z:
            keys = set(z.files)
            vf = ViewFeatures()
            for lv in LEVELS:
                if f"seg_{lv}" in keys and f"emb_{lv}" in keys:
                    vf.indexed[f"clip_{lv}"] = (z[f"seg_{lv}"].astype(np.int64), z[f"emb_{lv}"].astype(np.float32))
                elif f"clip_{lv}" in keys:
                    vf.dense[f"clip_{lv}"] = z[f"clip_{lv}"].astype(np.float32)
            if "dino" in keys:
                vf.dense["dino"] = z["dino"].astype(np.float32)
    except FileNotFoundError:
        raise GautoaoError(f"{path} is missing: run the preprocess stage first") from None
    except UNREADABLE as exc:
        raise GautoaoError(f"{path}: corrupt preprocess output ({exc}); re-run the preprocess stage") from None
    if not vf.sets():
        raise GautoaoError(f"{path}: no clip_<level>/seg_<level> or dino arrays; re-run the preprocess stage")
    return vf


@dataclass
class LiftInputs:
    """What lifting needs: V views (poses, masks) and their features at (h, w)."""

    T_E_C: np.ndarray            # float64 (V, 4, 4)
    intrinsics: Intrinsics       # at the feature resolution
    masks: np.ndarray            # bool (V, h, w) object masks at the feature resolution (for crops)
    features: list[ViewFeatures]
    names: list[str]


def _mask_factor(vf: ViewFeatures, name: str) -> int:
    """How many times finer the index maps are than the dense maps (1 without dense maps)."""
    segs = [seg.shape for seg, _ in vf.indexed.values()]
    if not segs or not vf.dense:
        return 1
    h, w = next(iter(vf.dense.values())).shape[:2]
    H, W = segs[0]
    r = H // h
    if r < 1 or any(sh != (h * r, w * r) for sh in segs):
        raise GautoaoError(f"features of {name}: index maps {segs} are not an integer multiple of the dense maps "
                           f"({h}, {w}); re-run the preprocess stage")
    return r


def lift_inputs(preprocess_dir: Path, names: list[str], T_E_C: np.ndarray, full: Intrinsics,
                masks_full: np.ndarray) -> LiftInputs:
    """Load the features of the named frames; intrinsics and masks scaled to the feature size."""
    import cv2

    feats = [load_view_features(preprocess_dir, n) for n in names]
    for n, f in zip(names, feats, strict=True):
        f.mask_factor = _mask_factor(f, n)
    h, w = feats[0].size
    for n, f in zip(names, feats, strict=True):
        if f.size != (h, w):
            raise GautoaoError(f"features of {n} are {f.size[1]}x{f.size[0]}, others {w}x{h}; re-run the preprocess stage")
    masks = np.stack([cv2.resize(m.astype(np.uint8), (w, h), interpolation=cv2.INTER_NEAREST_EXACT) > 0 for m in masks_full])
    return LiftInputs(np.asarray(T_E_C, np.float64), full.scaled(w, h), masks, feats, list(names))


@dataclass
class Lifted:
    """Per-Gaussian features: set -> float32 (N, D); weight sums: set -> float32 (N,)."""

    features: dict[str, np.ndarray]
    weights: dict[str, np.ndarray]
    seconds: float
    renders: int


def _cameras_at(inputs: LiftInputs) -> Callable[[int], tuple[Any, Any]]:
    """factor f -> (viewmats, Ks) of the views rendered at f times the feature size (built once per f)."""
    h, w = inputs.masks.shape[1:]
    made: dict[int, tuple[Any, Any]] = {}

    def at(f: int) -> tuple[Any, Any]:
        if f not in made:
            intr = inputs.intrinsics if f == 1 else inputs.intrinsics.scaled(w * f, h * f)
            made[f] = camera_tensors(inputs.T_E_C, intr.K)
        return made[f]
    return at


def _passes(vf: ViewFeatures, sets: list[str]) -> dict[int, list[str]]:
    """The renders of one view: resolution factor -> the sets lifted at it. Index maps finer than the
    feature maps get a render of their own at their resolution; everything else shares one at factor 1."""
    r = vf.mask_factor
    out: dict[int, list[str]] = {}
    for s in sets:
        out.setdefault(r if (s in vf.indexed and r > 1) else 1, []).append(s)
    return out


def _targets(vf: ViewFeatures, group: list[str], box: tuple[int, int, int, int], f: int
             ) -> tuple[np.ndarray, list[tuple[str, str, int]]]:
    """(h', w', C) float32 target channels of ``group`` inside ``box`` (feature pixels) at factor ``f``:
    per set [one-hot masks | dense features] + a validity channel; and their layout (set, kind, width)."""
    x0, y0, x1, y1 = box
    blocks, layout = [], []
    for s in group:
        if s in vf.indexed:
            blocks.append(vf.coverage(s, box, at_masks=f > 1))
            layout.append((s, "indexed", vf.indexed[s][1].shape[0]))
        else:
            d = vf.dense[s][y0:y1, x0:x1]
            valid = (np.abs(d).sum(-1, keepdims=True) > 0).astype(np.float32)
            blocks.append(np.concatenate([d, valid], -1))
            layout.append((s, "dense", d.shape[-1]))
    return np.ascontiguousarray(np.concatenate(blocks, -1)), layout


def lift_learning_free(splatter: Any, model: GaussianModel, inputs: LiftInputs, sets: list[str] | None = None, *,
                       crop: bool = True, margin: float = 0.25) -> Lifted:
    """Blending-weight average of the 2D features of every set over all views (module docstring)."""
    import torch

    t0 = time.perf_counter()
    sets = sets or inputs.features[0].sets()
    p = model.torch_params()
    means, quats, scales, opac = (t.detach() for t in activated(p))
    n = len(model)
    dims = {s: inputs.features[0].dim(s) for s in sets}
    num = {s: torch.zeros(n, dims[s]) for s in sets}
    den = {s: torch.zeros(n) for s in sets}
    cams = _cameras_at(inputs)
    boxes = view_boxes(inputs.masks, crop, margin)
    renders = 0
    for k in progress(range(len(inputs.names)), desc="lift", unit="view"):
        vf = inputs.features[k]
        x0, y0, x1, y1 = (int(v) for v in boxes[k])
        box = (x0, y0, x1, y1)
        for f, group in _passes(vf, sets).items():
            target, layout = _targets(vf, group, box, f)
            g = splatter.weighted_sums(means, quats, scales, opac, torch.from_numpy(target)[None],
                                       *crop_view(*cams(f), k, [v * f for v in box]))
            renders += 1
            c = 0
            for s, kind, m in layout:
                block = g[:, c:c + m + 1] / float(f * f)  # per feature pixel, as the dense sets
                c += m + 1
                if kind == "indexed":
                    # only the Gaussians that touch a mask pixel here (a fraction of them) get a product
                    rows = torch.nonzero(block[:, m] > 0).squeeze(1)
                    if len(rows):
                        num[s].index_add_(0, rows, block[rows, :m] @ torch.from_numpy(vf.indexed[s][1]))
                else:
                    num[s] += block[:, :m]
                den[s] += block[:, m]
    feats, weights = {}, {}
    for s in sets:
        w = den[s]
        mean = num[s] / w.clamp_min(MIN_WEIGHT)[:, None]
        mean[w < MIN_WEIGHT] = 0
        feats[s] = mean.numpy().astype(np.float32)
        weights[s] = w.numpy().astype(np.float32)
    secs = time.perf_counter() - t0
    log.info(f"learning-free lifting of {', '.join(sets)}: {len(inputs.names)} views, {renders} renders, "
             f"{secs:.1f} s")
    return Lifted(feats, weights, secs, renders)


# ----------------------------------------------------------------------------- LangSplat baseline
ENCODER_DIMS = (256, 128, 64, 32, 3)


def make_autoencoder(dim: int = 512) -> Any:
    """The LangSplat scene autoencoder: encoder dim-256-128-64-32-3, mirrored decoder 3-32-64-128-256-dim.

    Latents and decoded features are L2-normalised (as LangSplat does).
    """
    import torch
    from torch import nn

    def mlp(dims: list[int]) -> nn.Sequential:
        layers: list[nn.Module] = []
        for i in range(len(dims) - 1):
            layers.append(nn.Linear(dims[i], dims[i + 1]))
            if i < len(dims) - 2:
                layers.append(nn.ReLU())
        return nn.Sequential(*layers)

    class AutoEncoder(nn.Module):
        def __init__(self) -> None:
            super().__init__()
            enc = [dim, *ENCODER_DIMS]
            self.encoder = mlp(enc)
            self.decoder = mlp(enc[::-1])

        def encode(self, x: torch.Tensor) -> torch.Tensor:
            z = self.encoder(x)
            return z / z.norm(dim=-1, keepdim=True).clamp_min(1e-8)

        def decode(self, z: torch.Tensor) -> torch.Tensor:
            y = self.decoder(z)
            return y / y.norm(dim=-1, keepdim=True).clamp_min(1e-8)

    return AutoEncoder()


def _clip_samples(inputs: LiftInputs, levels: list[str], limit: int, rng: np.random.Generator) -> np.ndarray:
    """The scene's CLIP training vectors: every mask embedding (index maps), else sampled valid pixels."""
    rows = []
    for vf in inputs.features:
        for lv in levels:
            s = f"clip_{lv}"
            if s in vf.indexed:
                seg, emb = vf.indexed[s]
                # Weight masks by their pixel count, as training on pixels would.
                cnt = np.bincount(seg[seg >= 0], minlength=emb.shape[0])
                rows.append(np.repeat(emb, np.minimum(cnt, 50), axis=0))
            elif s in vf.dense:
                d = vf.dense[s].reshape(-1, vf.dense[s].shape[-1])
                d = d[np.abs(d).sum(1) > 0]
                if len(d) > 2000:
                    d = d[rng.choice(len(d), 2000, replace=False)]
                rows.append(d)
    data = np.concatenate(rows) if rows else np.zeros((0, 1), np.float32)
    if len(data) == 0:
        raise GautoaoError("LangSplat lifting: the preprocess output has no CLIP features")
    if len(data) > limit:
        data = data[rng.choice(len(data), limit, replace=False)]
    return data.astype(np.float32)


@dataclass
class LangSplatResult:
    """latents float32 (N, L, 3) per level; decoder state (float32 arrays); decoded features per level."""

    latents: np.ndarray
    levels: list[str]
    decoder: dict[str, np.ndarray]
    features: dict[str, np.ndarray]
    seconds: float
    ae_seconds: float
    ae_cosine: float


def decode_latents(decoder_state: dict[str, np.ndarray], latents: np.ndarray) -> np.ndarray:
    """(..., 3) latents -> (..., D) L2-normalised CLIP features with a stored decoder."""
    import torch

    dim = int(decoder_state[max(k for k in decoder_state if k.endswith(".bias"))].shape[0])
    ae = make_autoencoder(dim)
    ae.decoder.load_state_dict({k: torch.from_numpy(np.asarray(v, np.float32)) for k, v in decoder_state.items()})
    with torch.no_grad():
        z = torch.from_numpy(np.asarray(latents, np.float32))
        return ae.decode(z.reshape(-1, 3)).reshape(*z.shape[:-1], dim).numpy()


def lift_langsplat(splatter: Any, model: GaussianModel, inputs: LiftInputs, cfg: LiftConfig, *, seed: int = 0,
                   crop: bool = True, margin: float = 0.25) -> LangSplatResult:
    """Train the autoencoder, then the per-Gaussian latents of all levels (module docstring)."""
    import torch

    t0 = time.perf_counter()
    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    levels: list[str] = [lv for lv in LEVELS if f"clip_{lv}" in inputs.features[0].sets()]
    if not levels:
        raise GautoaoError("LangSplat lifting: no CLIP levels in the preprocess output")
    data = torch.from_numpy(_clip_samples(inputs, levels, 200_000, rng))
    dim = data.shape[1]
    ae = make_autoencoder(dim)
    opt = torch.optim.Adam(ae.parameters(), lr=1e-3)
    for _ in progress(range(cfg.ae_iterations), desc="autoencoder", unit="step"):
        batch = data[torch.randint(len(data), (min(4096, len(data)),))]
        rec = ae.decode(ae.encode(batch))
        loss = ((rec - batch) ** 2).sum(-1).mean() + 1e-3 * (1 - torch.cosine_similarity(rec, batch, -1)).mean()
        opt.zero_grad()
        loss.backward()
        opt.step()
    with torch.no_grad():
        probe = data[: min(len(data), 20000)]
        cos = float(torch.cosine_similarity(ae.decode(ae.encode(probe)), probe, -1).mean())
    ae_secs = time.perf_counter() - t0
    log.info(f"LangSplat autoencoder: {cfg.ae_iterations} steps on {len(data)} vectors, mean cosine "
             f"{cos:.3f}, {ae_secs:.1f} s")

    # Encoded latent maps per view: (h, w, 3L) targets and (h, w, L) validity.
    targets, valids = [], []
    with torch.no_grad():
        for vf in inputs.features:
            chans, val = [], []
            for lv in levels:
                s = f"clip_{lv}"
                if s in vf.indexed:
                    emb = vf.indexed[s][1]
                    lat = ae.encode(torch.from_numpy(emb)).numpy() if len(emb) else np.zeros((0, 3), np.float32)
                    cov = vf.coverage(s)
                    v = cov[..., -1]  # covered share: weights the pixel's loss
                    mp = (cov[..., :-1] @ lat) / np.maximum(v, 1e-12)[..., None]
                else:
                    d = vf.dense[s]
                    v = np.abs(d).sum(-1) > 0
                    mp = np.zeros(d.shape[:2] + (3,), np.float32)
                    mp[v] = ae.encode(torch.from_numpy(d[v])).numpy()
                chans.append(mp.astype(np.float32))
                val.append(np.repeat(v[..., None], 3, -1).astype(np.float32))
            targets.append(np.concatenate(chans, -1))
            valids.append(np.concatenate(val, -1))
    p = model.torch_params()
    means, quats, scales, opac = (t.detach() for t in activated(p))
    n = len(model)
    lat = torch.zeros(n, 3 * len(levels), requires_grad=True)
    lopt = torch.optim.Adam([lat], lr=cfg.latent_lr)
    vm, Ks = camera_tensors(inputs.T_E_C, inputs.intrinsics.K)
    boxes = view_boxes(inputs.masks, crop, margin)
    order: list[int] = []
    for _ in progress(range(cfg.latent_iterations), desc="langsplat", unit="step"):
        if not order:
            order = rng.permutation(len(inputs.names)).tolist()
        k = order.pop()
        x0, y0, x1, y1 = (int(v) for v in boxes[k])
        out = splatter.rasterize(means, quats, scales, opac, lat, *crop_view(vm, Ks, k, boxes[k]))
        tgt = torch.from_numpy(targets[k][y0:y1, x0:x1])[None]
        valid = torch.from_numpy(valids[k][y0:y1, x0:x1])[None]
        loss = ((out.colors - tgt).abs() * valid).sum() / valid.sum().clamp_min(1.0)
        lopt.zero_grad()
        loss.backward()
        lopt.step()
    latents = lat.detach().reshape(n, len(levels), 3)
    dec_state = {k: v.detach().numpy().astype(np.float32).copy() for k, v in ae.decoder.state_dict().items()}
    lat_np = latents.numpy().astype(np.float32)
    feats = {f"clip_{lv}": decode_latents(dec_state, lat_np[:, i]) for i, lv in enumerate(levels)}
    secs = time.perf_counter() - t0
    log.info(f"LangSplat lifting ({len(levels)} levels, {cfg.latent_iterations} latent steps): {secs:.1f} s")
    return LangSplatResult(lat_np, levels, dec_state, feats, secs, ae_secs, cos)
