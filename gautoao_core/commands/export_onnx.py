"""`gautoao export-onnx {clip,dino,sam,hf-clip,hf-dino,hf-sam}`: convert the torch models to the ONNX files the ONNX plugins read.

``clip`` / ``dino`` / ``sam`` load OpenCLIP / timm / segment-anything models (extras clip, dino,
sam); ``hf-clip`` / ``hf-dino`` / ``hf-sam`` load the same checkpoints the hf-* plugins read (a hub
id in the local Hugging Face cache or a folder; extra hf). All need the onnx extra. Run it on a
machine that has those packages and the weights; copy the written files to the machine that runs ``clip-onnx`` / ``dino-onnx`` /
``sam-onnx``. The default output folder is the default model folder ($GAUTOAO_MODELS or
~/.cache/gautoao/models), where those plugins look by default.
"""

from __future__ import annotations

import argparse
import shutil
from pathlib import Path


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("export-onnx", help="convert the torch CLIP / DINO / SAM models to ONNX files",
                       description=__doc__.split("\n\n")[0])
    p.set_defaults(func=lambda args: (p.print_help(), 2)[1])
    msub = p.add_subparsers(dest="model", metavar="MODEL", parser_class=type(p))

    c = msub.add_parser("clip", help="OpenCLIP -> clip_image.onnx, clip_text.onnx (+ the BPE vocabulary)")
    c.add_argument("--model", default="ViT-B-16", help="OpenCLIP architecture (default ViT-B-16)")
    c.add_argument("--pretrained", default="laion2b_s34b_b88k", help="OpenCLIP pretrained tag (default laion2b_s34b_b88k)")
    c.add_argument("--checkpoint", default=None, help="local checkpoint instead of the pretrained tag")
    _common_args(c)
    c.set_defaults(func=_clip)

    d = msub.add_parser("dino", help="timm DINO / DINOv2 ViT -> dino.onnx (fixed input size)")
    d.add_argument("--model", default="vit_small_patch14_dinov2.lvd142m", help="timm model name")
    d.add_argument("--checkpoint", default=None, help="local timm checkpoint instead of timm's pretrained weights")
    d.add_argument("--size", type=int, nargs=2, default=None, metavar=("H", "W"),
                   help="input size in pixels, multiples of the patch size (default: 640x480 scaled to a long side of 448)")
    _common_args(d)
    d.set_defaults(func=_dino)

    s = msub.add_parser("sam", help="segment-anything -> sam_encoder.onnx, sam_decoder.onnx")
    s.add_argument("--model-type", default="vit_h", help="vit_h (default), vit_l or vit_b")
    s.add_argument("--checkpoint", default=None, help="SAM checkpoint (default: $GAUTOAO_MODELS/<released file name>)")
    _common_args(s)
    s.set_defaults(func=_sam)

    defaults = {"hf-clip": "openai/clip-vit-base-patch16", "hf-dino": "facebook/dinov2-small", "hf-sam": "facebook/sam-vit-base"}
    for name, default in defaults.items():
        h = msub.add_parser(name, help=f"the {name} plugin's checkpoint (transformers) -> the files {name[3:]}-onnx reads")
        h.add_argument("--model", default=default, help=f"hub id or checkpoint folder (default {default})")
        h.add_argument("--allow-download", action="store_true", help="fetch a hub id missing from the local cache")
        if name == "hf-dino":
            h.add_argument("--size", type=int, nargs=2, default=None, metavar=("H", "W"),
                           help="input size in pixels, multiples of the patch size (default: 640x480 scaled to a long side of 448)")
        h.add_argument("--out", type=Path, default=None, help="output folder (default: $GAUTOAO_MODELS or ~/.cache/gautoao/models)")
        h.set_defaults(func=lambda args, name=name: _hf(name, args))


def _common_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", type=Path, default=None, help="output folder (default: $GAUTOAO_MODELS or ~/.cache/gautoao/models)")
    p.add_argument("--device", default="cpu", help="torch device used while exporting (default cpu)")


def _out(args: argparse.Namespace) -> Path:
    from gautoao_plugins.models._common import models_dir

    out = (args.out or models_dir()).expanduser()
    out.mkdir(parents=True, exist_ok=True)
    return out


def _report(paths: dict[str, Path]) -> int:
    for name, path in paths.items():
        print(f"wrote {name}: {path} ({path.stat().st_size / 1e6:.1f} MB)")
    return 0


def _clip(args: argparse.Namespace) -> int:
    from gautoao_plugins.models import clip, export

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
    from gautoao_plugins.models import dino, export

    ext = dino.make_dino_torch(dino.DinoTorchOptions(model_name=args.model, checkpoint=args.checkpoint, device=args.device))
    size = tuple(args.size) if args.size else dino.grid_size(480, 640, 448, ext.patch)
    if size[0] % ext.patch or size[1] % ext.patch:
        from gautoao_core.errors import ConfigError

        raise ConfigError(f"--size {size[0]} {size[1]} must be multiples of the model's patch size {ext.patch}")
    path = export.export_dino(ext.model.cpu(), _out(args) / "dino.onnx", size, ext.patch, ext.num_prefix)
    return _report({"dino": path})


def _sam(args: argparse.Namespace) -> int:
    from gautoao_plugins.models import export, sam

    seg = sam.make_sam_torch(sam.SamTorchOptions(model_type=args.model_type, checkpoint=args.checkpoint, device=args.device))
    return _report(export.export_sam(seg.sam.cpu(), _out(args)))


def _hf(plugin: str, args: argparse.Namespace) -> int:
    from gautoao_plugins.models.hf_export import export_checkpoint

    size = tuple(args.size) if getattr(args, "size", None) else None
    return _report(export_checkpoint(plugin, args.model, _out(args), args.allow_download, size))
