"""Per-frame preprocessing time of CLIP, DINO and SAM (hf-* plugins) at the real models' sizes.

Random weights with the architectures of CLIP ViT-B/16, DINOv2-S/14 and a SAM-family encoder
(``--sam``: ``vit-b``, SAM ViT-B, the default and the quality choice; ``slimsam-50`` or
``slimsam-77``, pruned SAM ViT-B, the speed choices; ``sam2-tiny``, ``sam2-small``, ``sam2-base-plus``,
SAM 2's Hiera encoders; see gautoao_plugins.models.hf_bench), one 640x480 frame, on the CPU (and on the GPU too when torch
sees one). Two totals: ``prompted`` is what the preprocess stage runs per frame (one SAM
embedding, the decoder on the projected object centre, CLIP on its three masks, DINO);
``automatic`` replaces the prompt by the 32x32-point automatic mask generator and CLIP on
``n_masks`` crops (all kept masks of three levels), LangSplat's per-frame work. Needs the hf extra.
"""

from __future__ import annotations

import argparse
import os

import numpy as np

from gautoao_core.errors import ConfigError, MissingDependencyError


def frame(height: int = 480, width: int = 640, seed: int = 0) -> np.ndarray:
    """A deterministic uint8 (H, W, 3) test image (smooth colour fields plus noise)."""
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[:height, :width] / max(height, width)
    base = np.stack([np.sin(6 * xx + 1), np.cos(5 * yy), np.sin(4 * (xx + yy))], -1)
    return np.clip(127 + 100 * base + rng.normal(0, 10, base.shape), 0, 255).astype(np.uint8)


#: the SAM encoders --sam offers (keys of gautoao_plugins.models.hf_bench.SAM_ARCHS and SAM2_ARCHS; kept here so
#: the CLI parser is built without importing the hf extra)
SAM_CHOICES = ("vit-b", "slimsam-50", "slimsam-77", "sam2-tiny", "sam2-small", "sam2-base-plus")
#: hf-sam's ``attention`` values
SAM_ATTENTION = ("auto", "blocked", "transformers")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``gautoao bench models`` beyond --json and --quick."""
    parser.add_argument("--sam", choices=SAM_CHOICES, default="vit-b",
                        help="SAM image encoder to build: vit-b (SAM ViT-B, the quality choice), slimsam-50 or "
                             "slimsam-77 (SlimSAM, SAM ViT-B pruned to half / a quarter of its width: the speed "
                             "choices), sam2-tiny, sam2-small or sam2-base-plus (SAM 2's Hiera-T / S / B+); "
                             "default vit-b")
    parser.add_argument("--device", choices=("all", "cpu", "cuda"), default="all",
                        help="where to time the frame: all (the CPU, and the GPU when torch sees one), cpu or cuda; "
                             "default all")
    parser.add_argument("--sam-attention", choices=SAM_ATTENTION, default="auto",
                        help="hf-sam's attention option for the encoder: auto (blocked on the CPU), blocked or "
                             "transformers; default auto")


def run(json: bool = False, quick: bool = False, n_masks: int = 120, points_per_side: int = 32,
        sam: str = "vit-b", sam_attention: str = "auto", device: str = "all") -> list[dict]:
    """Time one frame per device; ``quick``: tiny models, 4x4 grid, 6 masks (a smoke run); ``sam``:
    the SAM encoder (one of :data:`SAM_CHOICES`); ``sam_attention``: hf-sam's ``attention``;
    ``device``: ``all`` (the CPU, and CUDA when torch sees a GPU), ``cpu`` or ``cuda``."""
    try:
        import torch

        from . import hf_bench
    except ImportError as exc:
        raise MissingDependencyError("transformers", "hf", "gautoao bench models") from exc
    from gautoao_core.benchmarks.dedup import synthetic_masks
    from gautoao_core.masks import AmgOptions

    if quick:
        n_masks, points_per_side = 6, 4
    image = frame()
    masks, _ = synthetic_masks(n_masks, *image.shape[:2])
    if device == "cuda" and not torch.cuda.is_available():
        raise ConfigError("bench models --device cuda: torch sees no CUDA GPU; use --device cpu (or all)")
    if device not in ("all", "cpu", "cuda"):
        raise ConfigError(f"bench models: unknown device '{device}'; choose all, cpu or cuda")
    devices = {"all": ["cpu"] + (["cuda"] if torch.cuda.is_available() else []), "cpu": ["cpu"], "cuda": ["cuda"]}[device]
    rows: list[dict] = []
    for dev in devices:
        clip, dino, seg = hf_bench.build(quick, dev, AmgOptions(points_per_side=points_per_side), sam, sam_attention)
        t = hf_bench.bench_frame(image, masks, clip, dino, seg, sync=torch.cuda.synchronize if dev == "cuda" else None)
        for suffix in ("", "_cpu"):
            t["prompted_total" + suffix] = sum(t[k + suffix] for k in ("sam_embed", "sam_prompted", "clip_3_masks", "dino"))
            t["automatic_total" + suffix] = sum(t[k + suffix] for k in ("sam_embed", "sam_amg", "clip_masks", "dino"))
        rows.append({"benchmark": "models", "device": dev, "sam": sam, "sam_checkpoint": hf_bench.sam_checkpoint(sam),
                     "sam_attention": sam_attention,
                     "size": "640x480", "quick": quick, "n_masks": n_masks,
                     "points_per_side": points_per_side, "cpus": os.cpu_count(),
                     "torch_threads": torch.get_num_threads(), "load_avg_1m": round(os.getloadavg()[0], 2),
                     **{k: round(v, 3) for k, v in t.items()}})
    if not json:
        keys = ["sam_embed", "sam_prompted", "sam_amg", "clip_3_masks", "clip_masks", "dino", "prompted_total",
                "automatic_total"]
        print(f"{'stage (s/frame)':<18}" + "".join(f"{r['device'] + ' wall':>11}{'CPU':>9}" for r in rows))
        for k in keys:
            print(f"{k:<18}" + "".join(f"{r[k]:>11.3f}{r[k + '_cpu']:>9.3f}" for r in rows))
        print(f"SAM encoder: {sam} ({rows[0]['sam_checkpoint']} sizes, attention {sam_attention}); masks for CLIP: {n_masks}; AMG grid {points_per_side}x{points_per_side}; AMG masks kept "
              f"(random weights): {', '.join(str(int(r['amg_masks_kept'])) for r in rows)}; "
              f"load average {rows[0]['load_avg_1m']} on {rows[0]['cpus']} CPUs")
    return rows
