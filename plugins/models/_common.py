"""Helpers shared by the real-model plugins: weight locations, file identity, lazy imports.

Nothing heavy is imported here; torch and onnxruntime are imported inside the functions.
"""

from __future__ import annotations

import functools
import hashlib
import importlib
import importlib.util
import json
import os
from pathlib import Path
from typing import Any

import numpy as np

from gautoao_core.errors import MissingDependencyError, PluginError, ShapeError
from gautoao_core.types import ImageInput, check_shape

#: Environment variable naming the folder where model files are looked up by default.
MODELS_DIR_ENV = "GAUTOAO_MODELS"


class MissingModelFileError(PluginError):
    """A model weight file the plugin needs does not exist. The message says where to put it."""


def models_dir() -> Path:
    """Default folder of model files: ``$GAUTOAO_MODELS`` or ``~/.cache/gautoao/models``."""
    env = os.environ.get(MODELS_DIR_ENV, "").strip()
    return Path(env).expanduser() if env else Path.home() / ".cache" / "gautoao" / "models"


def resolve_model_path(value: str | None, default_name: str) -> Path:
    """``value`` expanded, or ``models_dir()/default_name`` when empty; a bare name is looked up in models_dir()."""
    if not value:
        return models_dir() / default_name
    p = Path(value).expanduser()
    if not p.is_absolute() and not p.exists() and len(p.parts) == 1:
        return models_dir() / p
    return p


def missing_file_message(path: Path, what: str, how: str) -> str:
    return (f"{what} not found at '{path}'; put the file there (or set the option to its path; the default "
            f"folder is ${MODELS_DIR_ENV} or ~/.cache/gautoao/models). {how}").strip()


def require_file(path: Path, what: str, how: str = "") -> Path:
    """Return ``path`` if it is a file, else raise MissingModelFileError saying where to put it."""
    if not path.is_file():
        raise MissingModelFileError(missing_file_message(path, what, how))
    return path


def file_reason(path: Path, what: str, how: str = "") -> str | None:
    """check() helper: None when ``path`` is a file, else the message of require_file."""
    return None if path.is_file() else missing_file_message(path, what, how)


def load_weights(path: Path, what: str, extra: str) -> dict[str, Any]:
    """The tensors of a checkpoint file, read without running code from it.

    ``.safetensors`` files are plain tensors by format; anything else goes through
    ``torch.load(weights_only=True)``, which refuses pickled objects other than tensors and plain
    containers (a crafted ``.pth`` could otherwise run code when unpickled). A training checkpoint's
    ``state_dict`` / ``model`` entry is unwrapped and a ``module.`` prefix (DataParallel) dropped.
    Raises PluginError naming the file when it does not load that way.
    """
    try:
        if path.suffix == ".safetensors":
            st = import_module("safetensors.torch", "safetensors", extra, what)
            state: Any = st.load_file(str(path), device="cpu")
        else:
            import torch

            state = torch.load(path, map_location="cpu", weights_only=True)
    except (MissingDependencyError, PluginError):
        raise
    except Exception as exc:  # unpickling refused, truncated or not a checkpoint: never retried unsafely
        raise PluginError(f"{what}: '{path}' does not load as plain tensors ({type(exc).__name__}); use the "
                          "released weights file or a .safetensors copy (a checkpoint that needs full unpickling "
                          "could run code)") from None
    for key in ("state_dict", "model"):
        if isinstance(state, dict) and isinstance(state.get(key), dict):
            state = state[key]
    if not isinstance(state, dict):
        raise PluginError(f"{what}: '{path}' holds a {type(state).__name__}, not a dict of tensors")
    return {k.removeprefix("module."): v for k, v in state.items()}


def has_module(name: str) -> bool:
    try:
        return importlib.util.find_spec(name) is not None
    except (ImportError, ValueError):
        return False


def module_reason(module: str, package: str, extra: str) -> str | None:
    """check() helper: None when ``module`` is importable, else what to install."""
    if has_module(module):
        return None
    return f"the optional package '{package}' is not installed; run: pip install 'gautoao[{extra}]'"


@functools.cache
def torchvision_error() -> str | None:
    """None when torchvision imports here, else why not (PyPI's CUDA wheel fails beside a CPU torch)."""
    if not has_module("torchvision"):
        return "torchvision is not installed"
    try:
        importlib.import_module("torchvision")
    except Exception as exc:  # a mismatched build raises RuntimeError ("operator torchvision::nms does not exist")
        return f"torchvision does not import here ({type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''})"
    return None


def torchvision_reason(module: str, package: str, extra: str, alternative: str) -> str | None:
    """check() helper of the torchvision-based plugins: the package, then torchvision itself.

    Either message names the transformers plugin that does the same job without torchvision.
    """
    instead = f"or use '{alternative}' (pip install 'gautoao[hf]'), which needs no torchvision"
    reason = module_reason(module, package, extra)
    if reason:
        return f"{reason} (it needs a torchvision that matches torch); {instead}"
    err = torchvision_error()
    return None if err is None else f"'{package}' needs torchvision and {err}; {instead}"


def import_module(module: str, package: str, extra: str, what: str) -> Any:
    """Import ``module`` or raise MissingDependencyError naming the extra."""
    try:
        return importlib.import_module(module)
    except ImportError as exc:
        if exc.name is not None and exc.name.split(".")[0] != module.split(".")[0]:
            # the package is there but one of its own dependencies is missing or broken
            raise PluginError(f"{what}: importing '{module}' failed: {exc}; reinstall with pip install 'gautoao[{extra}]'") from exc
        raise MissingDependencyError(package, extra, what) from exc


def file_fingerprint(path: Path) -> dict[str, Any]:
    """Cheap identity of a model file: absolute path, size, mtime and the SHA-256 of its first MiB.

    Hashing a multi-GB checkpoint completely on every run would cost seconds; size + mtime + a
    head hash changes whenever the file is replaced.
    """
    st = path.stat()
    h = hashlib.sha256()
    with open(path, "rb") as f:
        h.update(f.read(1 << 20))
    return {"path": str(path.resolve()), "size": st.st_size, "mtime_ns": st.st_mtime_ns, "sha256_head": h.hexdigest()}


def identity_string(name: str, options: Any, files: dict[str, Path] | None = None, **extra: Any) -> str:
    """JSON identity (cache key) of a component: plugin name, all options, model file fingerprints."""
    payload: dict[str, Any] = {"plugin": name, "options": options.model_dump(mode="json")}
    if files:
        payload["files"] = {k: file_fingerprint(p) for k, p in sorted(files.items())}
    payload.update(extra)
    return json.dumps(payload, sort_keys=True)


def image_rgb(image: ImageInput | np.ndarray) -> np.ndarray:
    """The uint8 HxWx3 RGB array of an ImageInput (or an array), checked."""
    rgb = image.rgb if isinstance(image, ImageInput) else image
    check_shape("image.rgb", rgb, (None, None, 3), np.uint8)
    return rgb


def check_masks(masks: np.ndarray, height: int, width: int) -> np.ndarray:
    masks = np.asarray(masks)
    if masks.dtype != np.bool_:
        raise ShapeError(f"masks: expected dtype bool, got {masks.dtype}")
    check_shape("masks", masks, (None, height, width))
    return masks


def onnx_session(path: Path, what: str, providers: list[str] | None = None):
    """An onnxruntime InferenceSession on ``path`` (CPU unless providers say otherwise)."""
    ort = import_module("onnxruntime", "onnxruntime", "onnx", what)
    require_file(path, f"{what} ONNX file", "Create it with `gautoao export-onnx` on a machine that has the torch model.")
    opts = ort.SessionOptions()
    opts.log_severity_level = 3
    available = ort.get_available_providers()
    chosen = [p for p in (providers or ["CPUExecutionProvider"]) if p in available] or ["CPUExecutionProvider"]
    try:
        return ort.InferenceSession(str(path), sess_options=opts, providers=chosen)
    except Exception as exc:  # onnxruntime raises its own exception types for corrupt files
        raise PluginError(f"{what}: cannot load ONNX file '{path}': {exc}") from exc


def torch_device(name: str) -> str:
    """Validate a torch device string; 'auto' = cuda when available, else cpu."""
    import torch

    if name == "auto":
        return "cuda" if torch.cuda.is_available() else "cpu"
    if name.startswith("cuda") and not torch.cuda.is_available():
        raise PluginError(f"device '{name}' requested but torch sees no CUDA GPU; use device: cpu (or auto)")
    return name


def l2_normalise(x: np.ndarray) -> np.ndarray:
    x = np.asarray(x, dtype=np.float32)
    return (x / np.maximum(np.linalg.norm(x, axis=-1, keepdims=True), 1e-12)).astype(np.float32)
