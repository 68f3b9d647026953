"""The models plugin's ``gautoao export-onnx`` sub-commands: ``clip``, ``dino``, ``sam``, ``hf-clip``,
``hf-dino``, ``hf-sam``.

``clip`` / ``dino`` / ``sam`` load OpenCLIP / timm / segment-anything models (extras clip, dino,
sam); ``hf-clip`` / ``hf-dino`` / ``hf-sam`` load the same checkpoints the hf-* plugins read (a hub
id in the local Hugging Face cache or a folder; extra hf). All need the onnx extra. The default
output folder is the default model folder ($GAUTOAO_MODELS or ~/.cache/gautoao/models), where the
``clip-onnx`` / ``dino-onnx`` / ``sam-onnx`` plugins look by default.
"""

from __future__ import annotations

import argparse
import shutil
from pathlib import Path

from gautoao_core.contributions import CommandSpec

_OUT_HELP = "output folder (default: $GAUTOAO_MODELS or ~/.cache/gautoao/models)"
_SIZE_HELP = "input size in pixels, multiples of the patch size (default: 640x480 scaled to a long side of 448)"
#: hf exporter -> the checkpoint its plugin reads by default.
HF_DEFAULTS = {"hf-clip": "openai/clip-vit-base-patch16", "hf-dino": "facebook/dinov2-small",
               "hf-sam": "facebook/sam-vit-base"}


def commands() -> list[CommandSpec]:
    """The export-onnx sub-commands of the models plugin."""
    specs = [
        CommandSpec("export-onnx", "clip", "OpenCLIP -> clip_image.onnx, clip_text.onnx (+ the BPE vocabulary)",
                    _clip_args, _clip),
        CommandSpec("export-onnx", "dino", "timm DINO / DINOv2 ViT -> dino.onnx (fixed input size)", _dino_args, _dino),
        CommandSpec("export-onnx", "sam", "segment-anything -> sam_encoder.onnx, sam_decoder.onnx", _sam_args, _sam),
    ]
    for name in HF_DEFAULTS:
        specs.append(CommandSpec("export-onnx", name,
                                 f"the {name} plugin's checkpoint (transformers) -> the files {name[3:]}-onnx reads",
                                 lambda p, name=name: _hf_args(name, p), lambda args, name=name: _hf(name, args)))
    return specs


def _common_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", type=Path, default=None, help=_OUT_HELP)
    p.add_argument("--device", default="cpu", help="torch device used while exporting (default cpu)")


def _clip_args(c: argparse.ArgumentParser) -> None:
    c.add_argument("--model", default="ViT-B-16", help="OpenCLIP architecture (default ViT-B-16)")
    c.add_argument("--pretrained", default="laion2b_s34b_b88k", help="OpenCLIP pretrained tag (default laion2b_s34b_b88k)")
    c.add_argument("--checkpoint", default=None, help="local checkpoint instead of the pretrained tag")
    _common_args(c)


def _dino_args(d: argparse.ArgumentParser) -> None:
    d.add_argument("--model", default="vit_small_patch14_dinov2.lvd142m", help="timm model name")
    d.add_argument("--checkpoint", default=None, help="local timm checkpoint instead of timm's pretrained weights")
    d.add_argument("--size", type=int, nargs=2, default=None, metavar=("H", "W"), help=_SIZE_HELP)
    _common_args(d)


def _sam_args(s: argparse.ArgumentParser) -> None:
    s.add_argument("--model-type", default="vit_h", help="vit_h (default), vit_l or vit_b")
    s.add_argument("--checkpoint", default=None, help="SAM checkpoint (default: $GAUTOAO_MODELS/<released file name>)")
    _common_args(s)


def _hf_args(name: str, h: argparse.ArgumentParser) -> None:
    default = HF_DEFAULTS[name]
    h.add_argument("--model", default=default, help=f"hub id or checkpoint folder (default {default})")
    h.add_argument("--allow-download", action="store_true", help="fetch a hub id missing from the local cache")
    if name == "hf-dino":
        h.add_argument("--size", type=int, nargs=2, default=None, metavar=("H", "W"), help=_SIZE_HELP)
    h.add_argument("--out", type=Path, default=None, help=_OUT_HELP)


def _out(args: argparse.Namespace) -> Path:
    from ._common import models_dir

    out = (args.out or models_dir()).expanduser()
    out.mkdir(parents=True, exist_ok=True)
    return out


def _report(paths: dict[str, Path]) -> int:
    for name, path in paths.items():
        print(f"wrote {name}: {path} ({path.stat().st_size / 1e6:.1f} MB)")
    return 0


def _clip(args: argparse.Namespace) -> int:
    from . import clip, export

    ext = clip.make_open_clip(clip.OpenClipOptions(model_name=args.model, pretrained=args.pretrained,
                                                   checkpoint=args.checkpoint, device=args.device))
    out = _out(args)
    ctx = int(getattr(ext.model, "context_length", 77) or 77)
    paths = export.export_clip(ext.model.cpu(), out, image_size=ext.image_size, context_length=ctx)
    vocab = clip.default_bpe_path(None)
    if vocab.is_file() and vocab.parent.resolve() != out.resolve():
        paths["vocab"] = Path(shutil.copy(vocab, out / clip.BPE_FILE))
    return _report(paths)


def _dino(args: argparse.Namespace) -> int:
    from . import dino, export

    ext = dino.make_dino_torch(dino.DinoTorchOptions(model_name=args.model, checkpoint=args.checkpoint, device=args.device))
    size = tuple(args.size) if args.size else dino.grid_size(480, 640, 448, ext.patch)
    if size[0] % ext.patch or size[1] % ext.patch:
        from gautoao_core.errors import ConfigError

        raise ConfigError(f"--size {size[0]} {size[1]} must be multiples of the model's patch size {ext.patch}")
    path = export.export_dino(ext.model.cpu(), _out(args) / "dino.onnx", size, ext.patch, ext.num_prefix)
    return _report({"dino": path})


def _sam(args: argparse.Namespace) -> int:
    from . import export, sam

    seg = sam.make_sam_torch(sam.SamTorchOptions(model_type=args.model_type, checkpoint=args.checkpoint, device=args.device))
    return _report(export.export_sam(seg.sam.cpu(), _out(args)))


def _hf(plugin: str, args: argparse.Namespace) -> int:
    from .hf_export import export_checkpoint

    size = tuple(args.size) if getattr(args, "size", None) else None
    return _report(export_checkpoint(plugin, args.model, _out(args), args.allow_download, size))
