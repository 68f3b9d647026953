"""The torch factories' use of open_clip / timm / segment_anything, against stand-in modules.

The real packages cannot be imported on this machine (their torchvision dependency does not load
with the CPU torch here), so each test installs a stand-in module with the documented entry
points (``open_clip.create_model_and_transforms`` / ``get_tokenizer``, ``timm.create_model``,
``segment_anything.sam_model_registry``) that returns a tiny model, and checks what the factory
asks for and what it builds.
"""

from __future__ import annotations

import importlib.machinery
import os
import sys
import types

import numpy as np
import pytest
import torch
from gautoao_plugins.models import _common
from gautoao_plugins.models.clip_tokenizer import ClipTokenizer
from tiny_models import TinyCLIP, TinySam, TinyViT

from gautoao_core.errors import PluginError
from gautoao_core.types import ImageInput, Prompts

REAL_TORCHVISION_ERROR = _common.torchvision_error


@pytest.fixture(autouse=True)
def torchvision_stand_in(monkeypatch):
    """The stand-in packages need no torchvision; the check for it is tested on its own below."""
    monkeypatch.setattr(_common, "torchvision_error", lambda: None)


@pytest.mark.parametrize("name, kind, package, alt", [("open-clip", "feature_extractor", "open_clip", "hf-clip"),
                                                      ("dino-torch", "feature_extractor", "timm", "hf-dino"),
                                                      ("sam-torch", "segmenter", "segment_anything", "hf-sam")])
def test_without_torchvision_the_reason_names_the_hf_plugin(monkeypatch, models_registry, name, kind, package, alt):
    _module(monkeypatch, package)
    monkeypatch.setattr(_common, "torchvision_error", lambda: "torchvision does not import here (RuntimeError: x)")
    ok, reason = models_registry.get(kind, name).availability()
    assert not ok and "torchvision does not import here" in reason and f"'{alt}'" in reason


def test_torchvision_error_reports_a_broken_import(monkeypatch):
    import importlib

    check = REAL_TORCHVISION_ERROR
    check.cache_clear()
    monkeypatch.setattr(_common, "has_module", lambda name: True)
    real = importlib.import_module

    def fail(name, *a):
        if name == "torchvision":
            raise RuntimeError("operator torchvision::nms does not exist")
        return real(name, *a)

    monkeypatch.setattr(importlib, "import_module", fail)
    try:
        assert check() == ("torchvision does not import here "
                                               "(RuntimeError: operator torchvision::nms does not exist)")
    finally:
        check.cache_clear()


class _Payload:
    def __init__(self, marker):
        self.marker = str(marker)

    def __reduce__(self):  # unpickling runs a shell command: what a crafted .pth would do
        return (os.system, (f"touch '{self.marker}'",))


def _pickle_payload(path, marker):
    torch.save({"state_dict": {"w": torch.zeros(1)}, "extra": _Payload(marker)}, path)
    return path


def _module(monkeypatch, name, **attrs):
    mod = types.ModuleType(name)
    mod.__spec__ = importlib.machinery.ModuleSpec(name, None)
    mod.__version__ = "stand-in"
    for k, v in attrs.items():
        setattr(mod, k, v)
    monkeypatch.setitem(sys.modules, name, mod)
    return mod


def test_open_clip_factory(monkeypatch, bpe_file, tmp_path, models_registry, rgb):
    tok = ClipTokenizer(bpe_file, context_length=16)
    calls = []

    def create_model_and_transforms(name, pretrained=None, device="cpu"):
        calls.append((name, pretrained, device))
        model = TinyCLIP(tok.vocab_size, context_length=16)
        model.visual.image_size = (32, 32)  # OpenCLIP stores a tuple
        return model, None, None

    _module(monkeypatch, "open_clip", create_model_and_transforms=create_model_and_transforms,
            get_tokenizer=lambda name: tok)
    ext = models_registry.create("feature_extractor", "open-clip", {"device": "cpu"})
    assert calls[-1] == ("ViT-B-16", "laion2b_s34b_b88k", "cpu")
    assert ext.image_size == 32
    masks = np.zeros((2, *rgb.shape[:2]), bool)
    masks[0, :10], masks[1, 10:] = True, True
    assert ext.embed_masks(ImageInput(rgb), masks).shape == (2, 16)
    assert ext.embed_text(["a stem"]).shape == (1, 16)
    assert '"pretrained": "laion2b_s34b_b88k"' in ext.identity()
    # a local checkpoint (tensors only) is passed as the pretrained path and fingerprinted in the identity
    ckpt = tmp_path / "clip.pt"
    torch.save({"state_dict": {"w": torch.ones(2)}}, ckpt)
    ext2 = models_registry.create("feature_extractor", "open-clip", {"device": "cpu", "checkpoint": str(ckpt)})
    assert calls[-1][1] == str(ckpt) and "sha256_head" in ext2.identity()
    # one that needs full unpickling never reaches OpenCLIP's loader
    n_calls = len(calls)
    evil = _pickle_payload(tmp_path / "evil_clip.pt", tmp_path / "code-ran")
    with pytest.raises(PluginError, match=r"OpenCLIP checkpoint: '.*evil_clip.pt' does not load as plain tensors"):
        models_registry.create("feature_extractor", "open-clip", {"device": "cpu", "checkpoint": str(evil)})
    assert len(calls) == n_calls and not (tmp_path / "code-ran").exists()
    with pytest.raises(PluginError, match=r"OpenCLIP checkpoint not found at '.*nope.pt'"):
        models_registry.create("feature_extractor", "open-clip", {"checkpoint": str(tmp_path / "nope.pt")})


def test_timm_factory(monkeypatch, tmp_path, models_registry, rgb):
    calls = []

    def create_model(name, **kw):
        calls.append((name, kw))
        return TinyViT(patch=4)

    _module(monkeypatch, "timm", create_model=create_model)
    ext = models_registry.create("feature_extractor", "dino-torch", {"input_long_side": 32, "device": "cpu"})
    name, kw = calls[-1]
    assert name == "vit_small_patch14_dinov2.lvd142m" and kw["pretrained"] is True and kw["dynamic_img_size"] is True
    assert ext.patch == 4 and ext.num_prefix == 3
    assert ext.dense(ImageInput(rgb)).shape == (6, 8, 24)
    # a local checkpoint is loaded by the factory (tensors only), not by timm's unpickling loader
    from safetensors.torch import save_file

    trained = TinyViT(patch=4)
    for suffix in (".safetensors", ".pth"):
        ckpt = tmp_path / f"dino{suffix}"
        state = {k: v.contiguous() for k, v in trained.state_dict().items()}
        save_file(state, ckpt) if suffix == ".safetensors" else torch.save({"model": state}, ckpt)
        ext2 = models_registry.create("feature_extractor", "dino-torch", {"checkpoint": str(ckpt), "device": "cpu"})
        assert "checkpoint_path" not in calls[-1][1] and calls[-1][1]["pretrained"] is False
        for k, v in trained.state_dict().items():
            assert torch.equal(ext2.model.state_dict()[k], v), (suffix, k)
    evil = _pickle_payload(tmp_path / "evil.pth", tmp_path / "code-ran")
    with pytest.raises(PluginError, match=r"DINO checkpoint: '.*evil.pth' does not load as plain tensors"):
        models_registry.create("feature_extractor", "dino-torch", {"checkpoint": str(evil), "device": "cpu"})
    assert not (tmp_path / "code-ran").exists()
    torch.save({"other": torch.zeros(1)}, tmp_path / "wrong.pth")
    with pytest.raises(PluginError, match="DINO checkpoint does not fit model_name"):
        models_registry.create("feature_extractor", "dino-torch", {"checkpoint": str(tmp_path / "wrong.pth"), "device": "cpu"})


def test_segment_anything_factory(monkeypatch, tmp_path, models_registry, rgb):
    loaded = []

    def build_vit_b(checkpoint=None):
        loaded.append(checkpoint)
        return TinySam()

    _module(monkeypatch, "segment_anything", sam_model_registry={"vit_b": build_vit_b})
    monkeypatch.setenv(_common.MODELS_DIR_ENV, str(tmp_path))
    with pytest.raises(PluginError, match=r"SAM vit_b checkpoint not found at '.*sam_vit_b_01ec64.pth'.*release page"):
        models_registry.create("segmenter", "sam-torch", {"model_type": "vit_b"})
    trained = TinySam()
    torch.save(trained.state_dict(), tmp_path / "sam_vit_b_01ec64.pth")
    seg = models_registry.create("segmenter", "sam-torch", {"model_type": "vit_b", "device": "cpu"})
    assert loaded == [None]  # built empty: the factory loads the weights itself, as tensors only
    for k, v in trained.state_dict().items():
        assert torch.equal(seg.sam.state_dict()[k], v), k
    _pickle_payload(tmp_path / "sam_vit_b_01ec64.pth", tmp_path / "code-ran")
    with pytest.raises(PluginError, match=r"SAM vit_b checkpoint: '.*sam_vit_b_01ec64.pth' does not load as plain"):
        models_registry.create("segmenter", "sam-torch", {"model_type": "vit_b", "device": "cpu"})
    assert not (tmp_path / "code-ran").exists() and loaded == [None]
    ms = seg.segment(ImageInput(rgb), Prompts(points=np.array([[10.0, 10.0]])))
    assert ms.levels["whole"].masks.shape == (1, *rgb.shape[:2])
    (tmp_path / "sam_vit_q.pth").write_bytes(b"weights")
    with pytest.raises(PluginError, match="unknown SAM model_type 'vit_q'; valid: vit_b"):
        models_registry.create("segmenter", "sam-torch", {"model_type": "vit_q", "checkpoint": str(tmp_path / "sam_vit_q.pth")})
