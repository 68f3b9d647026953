"""What the ``hf-clip``, ``hf-dino`` and ``hf-sam`` plugins share: finding and loading a checkpoint.

A checkpoint is a folder in the transformers layout (``config.json`` + weights, as written by
``save_pretrained``) or a Hugging Face hub id, looked up in the local hub cache. Nothing is
downloaded unless the plugin's ``allow_download`` option is true; a missing checkpoint raises
:class:`MissingModelFileError` with the command that fetches it, and a checkpoint of another
model family (its ``config.json`` ``model_type``) raises :class:`PluginError` naming what was found.
transformers and torch are imported inside the functions only.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from gautoao_core.errors import PluginError

from . import HfOptions
from . import _common as C

EXTRA = "hf"
DTYPES = {"fp32": "float32", "fp16": "float16", "bf16": "bfloat16"}
#: Files fetched when downloading is allowed: configs, tokenizer files, torch weights (no TF / Flax /
#: OpenCLIP copies).
DOWNLOAD_PATTERNS = ["*.json", "*.safetensors", "*.txt", "*.model", "pytorch_model*.bin"]


def fetch_command(model: str) -> str:
    return f"hf download {model}"


def _is_path(model: str) -> bool:
    """A value that names a folder rather than a hub id ('owner/name')."""
    p = Path(model).expanduser()
    return p.exists() or p.is_absolute() or model.startswith((".", "~")) or len(p.parts) > 2


def checkpoint_folder(plugin: str, model: str, allow_download: bool) -> Path:
    """The local folder of ``model``: the folder itself, or the hub cache snapshot (downloaded if allowed)."""
    if _is_path(model):
        folder = Path(model).expanduser()
        if not (folder / "config.json").is_file():
            raise C.MissingModelFileError(
                f"{plugin}: no checkpoint at '{folder}' (want a folder with config.json in the transformers "
                "layout, as save_pretrained writes it, or a hub id such as openai/clip-vit-base-patch16)")
        return folder
    hub = C.import_module("huggingface_hub", "huggingface_hub", EXTRA, plugin)
    try:
        path = hub.snapshot_download(repo_id=model, local_files_only=not allow_download,
                                     allow_patterns=DOWNLOAD_PATTERNS)
    except Exception as exc:  # huggingface_hub raises its own types for "not cached", network and bad ids
        how = "" if allow_download else " (offline by default; or set allow_download: true)"
        raise C.MissingModelFileError(f"{plugin}: checkpoint '{model}' is not in the local Hugging Face cache "
                                      f"({type(exc).__name__}); fetch it with `{fetch_command(model)}`{how}") from exc
    return Path(path)


def cached_folder(model: str) -> Path | None:
    """The local folder of ``model`` if it is there (no network, no error), else None."""
    if _is_path(model):
        folder = Path(model).expanduser()
        return folder if (folder / "config.json").is_file() else None
    if not C.has_module("huggingface_hub"):
        return None
    from huggingface_hub import try_to_load_from_cache

    hit = try_to_load_from_cache(repo_id=model, filename="config.json")
    return Path(hit).parent if isinstance(hit, str) else None


def model_type(folder: Path) -> str:
    try:
        return str(json.loads((folder / "config.json").read_text()).get("model_type", "?"))
    except (OSError, json.JSONDecodeError) as exc:
        raise PluginError(f"'{folder / 'config.json'}' is not a readable transformers config: {exc}") from exc


def kind_reason(plugin: str, folder: Path, kinds: dict[str, str]) -> str | None:
    """None when the checkpoint's model_type is one of ``kinds`` (model_type -> what it is), else why not."""
    found = model_type(folder)
    if found in kinds:
        return None
    return (f"{plugin}: '{folder}' holds a '{found}' checkpoint (config.json model_type); {plugin} loads "
            f"{', '.join(f'{k} ({v})' for k, v in kinds.items())}")


def preprocessor_config(folder: Path) -> dict[str, Any]:
    """preprocessor_config.json of the checkpoint ({} when absent): the image mean/std it was trained with."""
    path = folder / "preprocessor_config.json"
    try:
        return dict(json.loads(path.read_text())) if path.is_file() else {}
    except json.JSONDecodeError as exc:
        raise PluginError(f"'{path}' is not valid JSON: {exc}") from exc


def load_model(plugin: str, opt: HfOptions, kinds: dict[str, str]) -> tuple[Any, Path, str]:
    """(model on its device in eval mode, checkpoint folder, torch device) for an hf-* plugin."""
    tf = C.import_module("transformers", "transformers", EXTRA, plugin)
    torch = C.import_module("torch", "torch", EXTRA, plugin)
    folder = checkpoint_folder(plugin, opt.model, opt.allow_download)
    reason = kind_reason(plugin, folder, kinds)
    if reason:
        raise PluginError(reason)
    device = C.torch_device(opt.device)
    tf.utils.logging.disable_progress_bar()
    try:
        model = tf.AutoModel.from_pretrained(str(folder), dtype=getattr(torch, DTYPES[opt.dtype]), local_files_only=True)
    except (OSError, ValueError) as exc:
        raise PluginError(f"{plugin}: cannot load the checkpoint in '{folder}': {exc}") from exc
    return model.to(device).eval(), folder, device


def check(plugin: str, opt: HfOptions | None, kinds: dict[str, str]) -> str | None:
    """Availability without loading or downloading anything.

    Without options (``gautoao plugins``): the packages only, since the checkpoint is a per-config
    choice. With options (a config being built): also that the checkpoint is there and of the right kind.
    """
    reason = C.module_reason("transformers", "transformers", EXTRA) or C.module_reason("safetensors", "safetensors", EXTRA)
    if reason or opt is None:
        return reason
    folder = cached_folder(opt.model)
    if folder is None:
        if opt.allow_download and not _is_path(opt.model):
            return None
        try:
            checkpoint_folder(plugin, opt.model, allow_download=False)
        except PluginError as exc:
            return str(exc)
        return None
    return kind_reason(plugin, folder, kinds)


def identity(plugin: str, opt: HfOptions, folder: Path) -> str:
    """Cache key: options, the checkpoint's config and weight files, the transformers version."""
    import transformers

    files = {p.name: p for p in sorted(folder.glob("*.safetensors"))} or {p.name: p for p in sorted(folder.glob("*.bin"))}
    files["config.json"] = folder / "config.json"
    return C.identity_string(plugin, opt.model_copy(update={"allow_download": False}), files,
                             transformers=transformers.__version__)


def to_tensor(x: Any, device: str, dtype: Any) -> Any:
    """A float numpy array on the model's device and dtype."""
    import torch

    return torch.from_numpy(x).to(device=device, dtype=dtype)
