"""Exports of a built scene that standard 3DGS viewers open (``gautoao export``).

``inria``: the output folder of the INRIA gaussian-splatting code, which its SIBR viewer and most
tools that follow it load::

    cfg_args                                   str(argparse.Namespace) of the training arguments
    cameras.json                               per capture view: id, img_name, width, height,
                                               position, rotation (camera-to-world, OpenCV axes), fx, fy
    point_cloud/iteration_<N>/point_cloud.ply  the INRIA attributes with SH padded to degree 3
                                               (45 f_rest), N = the fit's steps

``splat``: the compact ``.splat`` file of antimatter15's web viewer (and the viewers that read it):
no header, one 32-byte record per Gaussian, largest ``volume x opacity`` first::

    float32 x y z | float32 scale (linear) x3 | uint8 r g b a | uint8 quaternion w x y z (q/|q| * 128 + 128)

Both are in the scene's frame (E, see meta.json ``frame``). ``part`` keeps only the Gaussians of
one answer (``results/<task>/part.ply`` marks them in :data:`~gautoao_core.query.answer.PART_RGB`).
"""

from __future__ import annotations

import argparse
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from .capture import atomic_write_bytes, atomic_write_json
from .errors import GautoaoError
from .reconstruct.gaussians import C0, GaussianModel
from .reconstruct.meta import SceneMeta
from .reconstruct.scene import PLY_NAME, load_scene, ply_bytes

FORMATS = ("inria", "splat")
#: The SH degree the INRIA code and its viewers are built for (45 f_rest floats per vertex).
INRIA_SH_DEGREE = 3
SPLAT_RECORD = np.dtype([("position", "<f4", 3), ("scale", "<f4", 3), ("rgba", "u1", 4), ("rot", "u1", 4)])


# ----------------------------------------------------------------------------- Gaussians
def pad_sh(sh_rest: np.ndarray, degree: int = INRIA_SH_DEGREE) -> np.ndarray:
    """(N, K - 1, 3) higher-order SH -> (N, (degree + 1)^2 - 1, 3), the missing bands zero."""
    want = (degree + 1) ** 2 - 1
    if sh_rest.shape[1] > want:
        raise GautoaoError(f"the scene has SH degree above {degree}; the INRIA layout holds at most {degree}")
    out = np.zeros((sh_rest.shape[0], want, 3), np.float32)
    out[:, :sh_rest.shape[1]] = sh_rest
    return out


def subset(model: GaussianModel, idx: np.ndarray) -> GaussianModel:
    """The Gaussians ``idx`` of ``model`` (a new model; arrays copied)."""
    return replace(model, **{k: np.ascontiguousarray(v[idx]) for k, v in model.arrays().items()})


def splat_bytes(model: GaussianModel) -> bytes:
    """The ``.splat`` records of ``model`` (see the module docstring)."""
    model.validate()
    ls = model.log_scales.astype(np.float64)
    alpha = 1.0 / (1.0 + np.exp(-model.logit_opacities.astype(np.float64)))
    # the web viewer draws the file in order while it streams: the biggest, most opaque first
    order = np.argsort(-(np.exp(ls.sum(1)) * alpha), kind="stable")
    rec = np.zeros(len(model), SPLAT_RECORD)
    rec["position"] = model.means[order]
    rec["scale"] = np.exp(model.log_scales[order])
    rgba = np.concatenate([0.5 + C0 * model.sh0[order].astype(np.float64), alpha[order, None]], 1)
    rec["rgba"] = np.clip(rgba * 255, 0, 255).astype(np.uint8)
    q = model.quats[order].astype(np.float64)
    q = q / np.maximum(np.linalg.norm(q, axis=1, keepdims=True), 1e-12)
    rec["rot"] = np.clip(q * 128 + 128, 0, 255).astype(np.uint8)
    return rec.tobytes()


# ----------------------------------------------------------------------------- INRIA folder
def inria_cameras(meta: SceneMeta) -> list[dict[str, Any]]:
    """cameras.json entries of the scene's fitted views. INRIA stores the camera-to-world pose
    (the inverse of its world-to-camera [R | T]) in COLMAP's axes, which are OpenCV's, so the
    scene's T_E_C (OpenCV axes, with the fit's extrinsic correction) goes in as it is."""
    intr = meta.intrinsics
    names = meta.frames_used
    out = []
    for i, T_list in enumerate(meta.T_E_C):
        T = np.asarray(T_list, np.float64)
        name = Path(str(names[i])).stem if i < len(names) else f"{i:05d}"
        out.append({"id": i, "img_name": name, "width": intr.width if intr else 0, "height": intr.height if intr else 0,
                    "position": T[:3, 3].tolist(), "rotation": T[:3, :3].tolist(),
                    "fy": intr.fy if intr else 0.0, "fx": intr.fx if intr else 0.0})
    return out


def write_inria(out: Path, model: GaussianModel, meta: SceneMeta) -> Path:
    """The INRIA output folder in ``out``; returns the PLY's path."""
    iteration = meta.fit.steps
    ply = out / "point_cloud" / f"iteration_{iteration}" / PLY_NAME
    ply.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_bytes(ply, ply_bytes(model, pad_sh(np.asarray(model.sh_rest))))
    atomic_write_json(out / "cameras.json", inria_cameras(meta))
    # the INRIA code writes str(Namespace) of its arguments; its viewer reads sh_degree and source_path
    args = argparse.Namespace(data_device="cuda", eval=False, images="images", model_path=str(out.resolve()),
                              resolution=-1, sh_degree=INRIA_SH_DEGREE, source_path=meta.capture,
                              white_background=False)
    atomic_write_bytes(out / "cfg_args", str(args).encode())
    return ply


# ----------------------------------------------------------------------------- parts
def find_part(run_dir: Path, name: str) -> Path:
    """The result folder of the answer whose part (or task, or folder name) is ``name``."""
    from .query.result import read_results

    results = read_results(run_dir / "results")
    key = name.strip().lower()
    hits = [d for d, r in results if key in (r.part.lower(), r.task.lower(), d.name)]
    if not hits:
        known = ", ".join(f"'{r.part}' ({d.name})" for d, r in results) or "none"
        raise GautoaoError(f"no answer in {run_dir / 'results'} has part '{name}' (answers: {known}); "
                           f"answer it first with `gautoao query {run_dir} --task ...` or pass one of those")
    if len({d for d in hits}) > 1:
        raise GautoaoError(f"part '{name}' is the answer of several tasks ({', '.join(d.name for d in hits)}); "
                           "pass the task's folder name instead")
    return hits[0]


def part_indices(result_dir: Path, n: int) -> np.ndarray:
    """int64 indices of the part's Gaussians, read from the answer's part.ply (one vertex per scene
    Gaussian, the part's in PART_RGB)."""
    from .query.answer import PART_RGB

    path = result_dir / "part.ply"
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise GautoaoError(f"{path} is missing; answer the task again with `gautoao query`") from None
    end = data.find(b"end_header\n")
    head = data[:max(end, 0)].decode("ascii", "replace").split()
    try:
        count = int(head[head.index("vertex") + 1])
    except (ValueError, IndexError):
        raise GautoaoError(f"{path}: not a part.ply written by the query stage") from None
    if count != n:
        raise GautoaoError(f"{path} has {count} points but the scene has {n} Gaussians; the answer is from another "
                           "scene, answer the task again with `gautoao query`")
    rec = np.frombuffer(data[end + len(b"end_header\n"):], [("xyz", "<f4", 3), ("rgb", "u1", 3)], count=n)
    return np.flatnonzero((rec["rgb"] == np.asarray(PART_RGB, np.uint8)).all(1)).astype(np.int64)


# ----------------------------------------------------------------------------- the command's work
def export_run(run_dir: Path, fmt: str, out: Path | None = None, part: str | None = None) -> list[Path]:
    """Export ``RUN/scene`` (or one answer's part of it) as ``fmt``; returns the files written.

    Default destination: ``RUN/export/inria[-<part>]/`` or ``RUN/export/<scene|part>.splat``;
    ``out`` is the folder that takes the INRIA layout or the .splat file."""
    if fmt not in FORMATS:
        raise GautoaoError(f"unknown export format '{fmt}'; use one of {', '.join(FORMATS)}")
    scene_dir = run_dir / "scene"
    if not (scene_dir / PLY_NAME).exists():
        raise GautoaoError(f"{scene_dir / PLY_NAME} is missing: pass a run folder built by `gautoao run` "
                           "(or run its reconstruct stage first)")
    scene = load_scene(scene_dir)
    model, tag = scene.model, "scene"
    if part is not None:
        d = find_part(run_dir, part)
        idx = part_indices(d, len(model))
        if len(idx) == 0:
            raise GautoaoError(f"the answer in {d} selected no Gaussians; nothing to export for part '{part}'")
        model, tag = subset(model, idx), d.name
    meta = scene.meta
    if fmt == "inria":
        dest = out or run_dir / "export" / ("inria" if part is None else f"inria-{tag}")
        ply = write_inria(dest, model, meta)
        return [ply, dest / "cameras.json", dest / "cfg_args"]
    dest = (out or run_dir / "export") / f"{tag}.splat"
    dest.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_bytes(dest, splat_bytes(model))
    return [dest]
