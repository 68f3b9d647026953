"""Scene files of the reconstruct stage, in ``RUN/scene/``::

    point_cloud.ply   standard 3DGS PLY (binary little-endian float32: x y z nx ny nz f_dc_0..2
                      f_rest_* opacity scale_0..2 rot_0..3; opacity is a logit, scales are logs, rot
                      is wxyz), exactly the attributes of the INRIA 3DGS code, in its order: readers
                      that take a fixed float count per vertex from the SH degree read it as is
    extras.npz        the per-Gaussian parameters that are not INRIA attributes (same npz rules):
                        specular           float32 (N, 2) highlight of shading 'phong' (logit
                                           strength, log shininess)
    features.npz      lifted features (uncompressed zip of .npy, fixed timestamps: byte-stable):
                        sets               str (S,) names: clip_subpart, clip_part, clip_whole, dino
                        <set>              float16 (N, D)                     storage "fp16"
                        <set>.coef/.basis/.mean  float16 (N, k), float32 (k, D), (D,)  storage "pca"
                        <set>.weight       float32 (N,) blending-weight sum (0 = never observed)
                        langsplat.latents  float16 (N, L, 3), langsplat.levels str (L,),
                        langsplat.decoder.<param>  float32 decoder weights (LangSplat baseline)
    meta.json         :class:`~.meta.SceneMeta`: frames used, poses, intrinsics, config, versions,
                      timings, sizes, and the ``rasterizer`` the model was fitted with
                      (rasterize_mode, eps2d): queries render the scene that way (:func:`splatter_for_scene`)
    fit_history.json  the fit's loss and training PSNR every 10 steps (report.html plots it)
    ckpt.pt           fit checkpoint (``--resume``)

The Gaussians are fitted with the splatters' default "antialiased" mode (each opacity scaled per
view by Mip-Splatting's 2D filter, see ``gautoao_core.splat.projection.antialias``). Viewers that
render the classic 3DGS way show sub-pixel Gaussians slightly thicker and brighter than the fit
saw them.

Loading returns the stored arrays unchanged (bit-identical to what was saved) and decodes
features on access: ``load_scene(d).features["clip_part"]`` is float32 (N, D). Scenes written
with ``spec_*`` properties in the PLY (and no extras.npz) still load; their highlight comes from
the PLY.
"""

from __future__ import annotations

import io
import json
import os
import zipfile
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..capture import atomic_write_bytes, atomic_write_json
from ..errors import GautoaoError
from .gaussians import GaussianModel
from .meta import Rasterizer, SceneMeta

PLY_NAME = "point_cloud.ply"
FEATURES_NAME = "features.npz"
EXTRAS_NAME = "extras.npz"
HISTORY_NAME = "fit_history.json"
META_NAME = SceneMeta.FILE
CKPT_NAME = "ckpt.pt"
PLY_FIELDS = (["x", "y", "z", "nx", "ny", "nz", "f_dc_0", "f_dc_1", "f_dc_2", "opacity"]
              + [f"scale_{i}" for i in range(3)] + [f"rot_{i}" for i in range(4)])
PLY_DTYPE = np.dtype([(f, "<f4") for f in PLY_FIELDS])
_ZIP_TIME = (1980, 1, 1, 0, 0, 0)


# ----------------------------------------------------------------------------- PLY
#: Vertex properties of shading 'phong' in PLYs of older scenes (read, never written: extras.npz holds them).
SPEC_FIELDS = ["spec_strength", "spec_shininess"]


#: How scenes written before ``meta.json`` recorded their rasteriser were fitted: every splatter
#: then used gsplat's classic mode with a 0.3 px^2 low-pass.
LEGACY_RASTERIZER = Rasterizer(rasterize_mode="classic", eps2d=0.3)


def rasterizer_of(splatter: Any) -> Rasterizer | None:
    """``{rasterize_mode, eps2d}`` of a splatter whose options have both (the built-in ones), else None."""
    o = getattr(splatter, "options", None)
    if o is None or not hasattr(o, "rasterize_mode") or not hasattr(o, "eps2d"):
        return None
    return Rasterizer(rasterize_mode=str(o.rasterize_mode), eps2d=float(o.eps2d))


def splatter_for_scene(ref: Any, registry: Any, meta: SceneMeta) -> Any:
    """The splatter of config reference ``ref``, set to rasterise as the scene was fitted
    (``meta.rasterizer``; :data:`LEGACY_RASTERIZER` for scenes without the record). A model fitted
    in one mode renders differently in the other, so the scene's record wins over the config's
    options. Splatters without these options are created as configured."""
    splatter = ref.create(registry)
    want = meta.rasterizer or LEGACY_RASTERIZER
    have = rasterizer_of(splatter)
    if have is None or have == want:
        return splatter
    opts = splatter.options.model_copy(update=want.model_dump())
    return registry.create(ref.kind, ref.plugin, opts)


def ply_fields(n_rest: int) -> list[str]:
    """Vertex properties for ``n_rest`` higher-order SH coefficients per channel (INRIA order)."""
    return PLY_FIELDS[:9] + [f"f_rest_{i}" for i in range(3 * n_rest)] + PLY_FIELDS[9:]


def ply_bytes(model: GaussianModel, sh_rest: np.ndarray | None = None) -> bytes:
    """The binary PLY of ``model``: the INRIA attributes only (nx ny nz = the shading normals, zero
    without shading, as 3DGS writes them; f_rest_* only for SH degree > 0). ``sh_rest`` (N, K - 1, 3)
    replaces the model's higher-order SH (the INRIA export pads them to degree 3)."""
    model.validate()
    n = len(model)
    sh = np.asarray(model.sh_rest if sh_rest is None else sh_rest)
    n_rest = sh.shape[1]
    fields = ply_fields(n_rest)
    rec = np.zeros(n, np.dtype([(f, "<f4") for f in fields]))
    # INRIA layout: f_rest index = channel * (K - 1) + coefficient.
    rest = sh.transpose(0, 2, 1).reshape(n, -1)
    for i in range(3 * n_rest):
        rec[f"f_rest_{i}"] = rest[:, i]
    for i, a in enumerate("xyz"):
        rec[a] = model.means[:, i]
    assert model.normals is not None  # set by GaussianModel.__post_init__
    for i, a in enumerate(("nx", "ny", "nz")):
        rec[a] = model.normals[:, i]
    for i in range(3):
        rec[f"f_dc_{i}"] = model.sh0[:, i]
        rec[f"scale_{i}"] = model.log_scales[:, i]
    for i in range(4):
        rec[f"rot_{i}"] = model.quats[:, i]
    rec["opacity"] = model.logit_opacities
    header = "ply\nformat binary_little_endian 1.0\n" f"element vertex {n}\n"
    header += "".join(f"property float {f}\n" for f in fields) + "end_header\n"
    return header.encode("ascii") + rec.tobytes()


def write_ply(path: str | Path, model: GaussianModel) -> None:
    atomic_write_bytes(Path(path), ply_bytes(model))


def read_ply(path: str | Path) -> GaussianModel:
    """Read a 3DGS PLY (ours, one from the INRIA code, or an older scene's with ``spec_*``; other
    extra properties are skipped). Without ``spec_*`` the highlight is the model's default."""
    path = Path(path)
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise GautoaoError(f"{path} is missing: run the reconstruct stage first") from None
    end = data.find(b"end_header\n")
    if not data.startswith(b"ply\n") or end < 0:
        raise GautoaoError(f"{path}: not a PLY file")
    lines = data[:end].decode("ascii", "replace").splitlines()
    if "format binary_little_endian 1.0" not in lines:
        raise GautoaoError(f"{path}: only binary little-endian PLY files are supported")
    n, props, in_vertex = 0, [], False
    for ln in lines:
        parts = ln.split()
        if parts[:1] == ["element"]:
            in_vertex = parts[1] == "vertex"
            if in_vertex:
                n = int(parts[2])
        elif parts[:1] == ["property"] and in_vertex:
            if parts[1] not in ("float", "float32"):
                raise GautoaoError(f"{path}: vertex property {parts[-1]} is {parts[1]}, expected float")
            props.append(parts[2])
    missing = [f for f in PLY_FIELDS if f not in props and not f.startswith("n")]
    if missing:
        raise GautoaoError(f"{path}: not a 3DGS PLY (missing {', '.join(missing)})")
    dt = np.dtype([(p, "<f4") for p in props])
    body = data[end + len(b"end_header\n"):]
    if len(body) < n * dt.itemsize:
        raise GautoaoError(f"{path}: truncated ({len(body)} bytes for {n} vertices of {dt.itemsize} bytes)")
    rec = np.frombuffer(body, dt, count=n)

    def cols(names: list[str]) -> np.ndarray:
        return np.ascontiguousarray(np.stack([rec[c] for c in names], 1).astype(np.float32))

    n_rest = sum(p.startswith("f_rest_") for p in props) // 3
    rest = cols([f"f_rest_{i}" for i in range(3 * n_rest)]) if n_rest else np.zeros((n, 0), np.float32)
    sh_rest = np.ascontiguousarray(rest.reshape(n, 3, n_rest).transpose(0, 2, 1))
    normals = cols(["nx", "ny", "nz"]) if all(a in props for a in ("nx", "ny", "nz")) else None
    specular = cols(SPEC_FIELDS) if all(a in props for a in SPEC_FIELDS) else None
    return GaussianModel(cols(["x", "y", "z"]), cols([f"rot_{i}" for i in range(4)]), cols([f"scale_{i}" for i in range(3)]),
                         np.ascontiguousarray(rec["opacity"].astype(np.float32)), cols([f"f_dc_{i}" for i in range(3)]),
                         sh_rest, normals, specular)


# ----------------------------------------------------------------------------- features
def npz_bytes(arrays: dict[str, np.ndarray]) -> bytes:
    """An uncompressed .npz with fixed timestamps (the same arrays always give the same bytes)."""
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_STORED) as z:
        for name in sorted(arrays):
            arr = np.asarray(arrays[name])
            if arr.dtype == object:
                raise GautoaoError(f"feature array {name} has dtype object; only numeric and str arrays are stored")
            info = zipfile.ZipInfo(f"{name}.npy", date_time=_ZIP_TIME)
            with z.open(info, "w", force_zip64=True) as f:
                np.lib.format.write_array(f, np.ascontiguousarray(arr), allow_pickle=False)
    return buf.getvalue()


def pca_compress(x: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(coef float16 (N, k), basis float32 (k, D), mean float32 (D,)): top-k principal components."""
    x64 = x.astype(np.float64)
    mean = x64.mean(0)
    xc = x64 - mean
    k = min(k, x.shape[1], max(len(x), 1))
    cov = xc.T @ xc
    vals, vecs = np.linalg.eigh(cov)
    basis = vecs[:, ::-1][:, :k].T  # (k, D) rows = components, largest first
    # A fixed sign per component keeps the files reproducible.
    basis *= np.where(basis[np.arange(k), np.abs(basis).argmax(1)] < 0, -1.0, 1.0)[:, None]
    coef = xc @ basis.T
    return coef.astype(np.float16), basis.astype(np.float32), mean.astype(np.float32)


def feature_arrays(features: dict[str, np.ndarray], weights: dict[str, np.ndarray] | None = None, *,
                   storage: str = "fp16", pca_dim: int = 64, langsplat: Any = None) -> dict[str, np.ndarray]:
    """The arrays ``features.npz`` stores (see the module docstring)."""
    out: dict[str, np.ndarray] = {"sets": np.array(sorted(features), dtype=str)}
    for name, x in features.items():
        x = np.asarray(x, np.float32)
        if storage == "pca" and x.shape[1] > pca_dim:
            coef, basis, mean = pca_compress(x, pca_dim)
            out[f"{name}.coef"], out[f"{name}.basis"], out[f"{name}.mean"] = coef, basis, mean
        elif storage in ("fp16", "pca"):
            out[name] = x.astype(np.float16)
        else:
            raise GautoaoError(f"unknown feature storage '{storage}'; use fp16 or pca")
        if weights is not None and name in weights:
            out[f"{name}.weight"] = np.asarray(weights[name], np.float32)
    if langsplat is not None:
        out["langsplat.latents"] = np.asarray(langsplat.latents, np.float16)
        out["langsplat.levels"] = np.array(langsplat.levels, dtype=str)
        for k, v in langsplat.decoder.items():
            out[f"langsplat.decoder.{k}"] = np.asarray(v, np.float32)
    return out


class FeatureStore(Mapping):
    """Read-only mapping set name -> float32 (N, D), decoding PCA and LangSplat latents on access.

    ``raw`` holds the stored arrays exactly as in the file. Names: the learning-free sets
    (``clip_<level>``, ``dino``); with LangSplat latents also ``langsplat_clip_<level>``, and
    ``clip_<level>`` falls back to the LangSplat decoding when no learning-free CLIP is stored.
    """

    def __init__(self, raw: dict[str, np.ndarray]) -> None:
        self.raw = raw
        self._cache: dict[str, np.ndarray] = {}
        names = [str(s) for s in raw.get("sets", np.array([], dtype=str))]
        if "langsplat.latents" in raw:
            for lv in raw["langsplat.levels"]:
                names.append(f"langsplat_clip_{lv}")
                if f"clip_{lv}" not in names:
                    names.append(f"clip_{lv}")
        self._names = names

    def __iter__(self) -> Iterator[str]:
        return iter(self._names)

    def __len__(self) -> int:
        return len(self._names)

    def __contains__(self, name: object) -> bool:
        return name in self._names

    def __getitem__(self, name: str) -> np.ndarray:
        if name not in self._names:
            raise KeyError(name)
        if name not in self._cache:
            self._cache[name] = self._decode(name)
        return self._cache[name]

    def _decode(self, name: str) -> np.ndarray:
        r = self.raw
        if name in r:
            return r[name].astype(np.float32)
        if f"{name}.coef" in r:
            return (r[f"{name}.coef"].astype(np.float32) @ r[f"{name}.basis"] + r[f"{name}.mean"]).astype(np.float32)
        from .lift import decode_latents

        lv = name.removeprefix("langsplat_").removeprefix("clip_")
        levels = [str(x) for x in r["langsplat.levels"]]
        dec = {k.removeprefix("langsplat.decoder."): v for k, v in r.items() if k.startswith("langsplat.decoder.")}
        return decode_latents(dec, r["langsplat.latents"][:, levels.index(lv)].astype(np.float32))

    def weight(self, name: str) -> np.ndarray | None:
        """float32 (N,) blending-weight sums of a learning-free set (None if not stored)."""
        return self.raw.get(f"{name}.weight")


def bytes_per_gaussian(arrays: dict[str, np.ndarray], n: int) -> dict[str, float]:
    """Stored bytes per Gaussian: PLY (17 float32 at SH degree 0) and features (arrays with N rows only)."""
    per = sum(a.nbytes for a in arrays.values() if a.ndim >= 1 and a.shape[0] == n and a.dtype.kind == "f")
    shared = sum(a.nbytes for a in arrays.values() if not (a.ndim >= 1 and a.shape[0] == n and a.dtype.kind == "f"))
    return {"ply": float(PLY_DTYPE.itemsize), "features": per / max(n, 1), "shared_bytes": float(shared)}


def read_npz(path: Path) -> dict[str, np.ndarray]:
    """Every array of a scene .npz (no pickles: data never runs code)."""
    try:
        with np.load(path, allow_pickle=False) as z:
            return {k: z[k] for k in z.files}
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as exc:
        raise GautoaoError(f"{path}: corrupt ({exc}); re-run the reconstruct stage") from None


# ----------------------------------------------------------------------------- extras
#: GaussianModel fields stored in extras.npz rather than the PLY, with their per-Gaussian shape.
EXTRA_FIELDS = {"specular": 2}


def extra_arrays(model: GaussianModel) -> dict[str, np.ndarray]:
    """The arrays extras.npz stores for ``model``."""
    return {k: np.asarray(getattr(model, k), np.float32) for k in EXTRA_FIELDS}


def apply_extras(model: GaussianModel, arrays: Mapping[str, np.ndarray], path: Path) -> None:
    """Set the model's extra fields from extras.npz (checked against the PLY's Gaussian count)."""
    for k, width in EXTRA_FIELDS.items():
        if k not in arrays:
            continue
        a = arrays[k]
        if a.shape != (len(model), width) or a.dtype != np.float32:
            raise GautoaoError(f"{path}: {k} is {a.dtype} {a.shape}, expected float32 ({len(model)}, {width}) for "
                               "the PLY's Gaussians; the files are from different runs, re-run the reconstruct stage")
        setattr(model, k, a)


# ----------------------------------------------------------------------------- scene
@dataclass
class Scene:
    """A loaded scene: the Gaussians, their features (decoded on access) and the metadata."""

    model: GaussianModel
    features: FeatureStore
    meta: SceneMeta


def save_scene(scene_dir: str | Path, model: GaussianModel, feature_arrays_: dict[str, np.ndarray] | None,
               meta: SceneMeta | Mapping[str, Any]) -> dict[str, int]:
    """Write the PLY, extras.npz, the features sidecar (if any) and meta.json atomically; returns file
    sizes. A mapping ``meta`` is validated as a :class:`SceneMeta` first."""
    d = Path(scene_dir)
    record = meta if isinstance(meta, SceneMeta) else SceneMeta.from_data(dict(meta), d / META_NAME)
    d.mkdir(parents=True, exist_ok=True)
    write_ply(d / PLY_NAME, model)
    atomic_write_bytes(d / EXTRAS_NAME, npz_bytes(extra_arrays(model)))
    sizes = {PLY_NAME: (d / PLY_NAME).stat().st_size, EXTRAS_NAME: (d / EXTRAS_NAME).stat().st_size}
    if feature_arrays_ is not None:
        atomic_write_bytes(d / FEATURES_NAME, npz_bytes(feature_arrays_))
        sizes[FEATURES_NAME] = (d / FEATURES_NAME).stat().st_size
    elif (d / FEATURES_NAME).exists():
        os.unlink(d / FEATURES_NAME)  # a stale sidecar would not match the new Gaussians
    record.write(d / META_NAME)
    return sizes


def save_fit_history(scene_dir: str | Path, history: list[dict[str, Any]], densify: list[dict[str, Any]]) -> None:
    """fit_history.json: the Fitter's record (``step``, ``loss``, ``psnr`` of the batch view over its
    object mask in dB, ``n`` Gaussians; every 10 steps and at the last) and its densification events."""
    atomic_write_json(Path(scene_dir) / HISTORY_NAME, {"points": history, "densify": densify})


def load_fit_history(scene_dir: str | Path) -> list[dict[str, Any]]:
    """The fit's points of fit_history.json (``[]`` when the scene has none)."""
    path = Path(scene_dir) / HISTORY_NAME
    if not path.exists():
        return []
    try:
        pts = json.loads(path.read_text()).get("points", [])
    except (json.JSONDecodeError, AttributeError) as exc:
        raise GautoaoError(f"{path}: corrupt ({exc}); re-run the reconstruct stage") from None
    return [p for p in pts if isinstance(p, dict) and "step" in p]


def load_scene(scene_dir: str | Path) -> Scene:
    """Read a scene folder written by :func:`save_scene` (features optional)."""
    d = Path(scene_dir)
    model = read_ply(d / PLY_NAME)
    if (d / EXTRAS_NAME).exists():
        apply_extras(model, read_npz(d / EXTRAS_NAME), d / EXTRAS_NAME)
    raw: dict[str, np.ndarray] = {}
    if (d / FEATURES_NAME).exists():
        raw = read_npz(d / FEATURES_NAME)
        for k, v in raw.items():
            if v.ndim >= 1 and v.dtype.kind == "f" and not k.startswith("langsplat.decoder") and not k.endswith(
                    (".basis", ".mean")) and v.shape[0] != len(model):
                raise GautoaoError(f"{d / FEATURES_NAME}: {k} has {v.shape[0]} rows but the PLY has {len(model)} "
                                   "Gaussians; the files are from different runs")
    meta = SceneMeta.read(d / META_NAME) if (d / META_NAME).exists() else SceneMeta()
    return Scene(model, FeatureStore(raw), meta)
