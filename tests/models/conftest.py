"""Fixtures: tiny models of the real architectures, exported to ONNX in temporary folders.

Nothing is downloaded: the weights are random, the BPE vocabulary is learned here from a few
sentences, and every ONNX file is written by gautoao_plugins.models.export from the tiny torch model.
"""

from __future__ import annotations

import gzip
import sys
from collections import Counter
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent))

CORPUS = ("a photo of a sunflower stem and petals; the vase holds a bouquet of sunflowers. "
          "the robot gripper holds the mug by its handle. object things stuff texture stem handle "
          "lid spout cup mug bottle cap. 123 rock'n'roll can't won't")


def learn_bpe(text: str, n_merges: int) -> list[tuple[str, str]]:
    """Learn merges the textbook way (most frequent adjacent pair), on CLIP's byte symbols."""
    import regex
    from gautoao_plugins.models.clip_tokenizer import bytes_to_unicode

    enc = bytes_to_unicode()
    pat = regex.compile(r"""'s|'t|'re|'ve|'m|'ll|'d|[\p{L}]+|[\p{N}]|[^\s\p{L}\p{N}]+""", regex.IGNORECASE)
    words = Counter()
    for piece in pat.findall(text.lower()):
        chars = [enc[b] for b in piece.encode()]
        words[tuple(chars[:-1] + [chars[-1] + "</w>"])] += 1
    merges: list[tuple[str, str]] = []
    for _ in range(n_merges):
        pairs = Counter()
        for w, c in words.items():
            for a, b in zip(w, w[1:], strict=False):
                pairs[(a, b)] += c
        if not pairs:
            break
        best = max(pairs.items(), key=lambda kv: (kv[1], kv[0]))[0]
        merges.append(best)
        new = Counter()
        for w, c in words.items():
            out, k = [], 0
            while k < len(w):
                if k < len(w) - 1 and (w[k], w[k + 1]) == best:
                    out.append(w[k] + w[k + 1])
                    k += 2
                else:
                    out.append(w[k])
                    k += 1
            new[tuple(out)] += c
        words = new
    return merges


@pytest.fixture(scope="session")
def bpe_file(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("bpe") / "tiny_bpe.txt.gz"
    merges = learn_bpe(CORPUS, 120)
    with gzip.open(path, "wt", encoding="utf-8") as f:
        f.write("#version: tiny test vocabulary\n" + "\n".join(f"{a} {b}" for a, b in merges) + "\n")
    return path


@pytest.fixture(scope="session")
def tiny_clip(tmp_path_factory, bpe_file):
    """(torch model, tokenizer, folder with clip_image.onnx + clip_text.onnx)."""
    import torch
    from gautoao_plugins.models.clip_tokenizer import ClipTokenizer
    from gautoao_plugins.models.export import export_clip
    from tiny_models import TinyCLIP

    torch.manual_seed(0)
    tok = ClipTokenizer(bpe_file, context_length=16)
    model = TinyCLIP(vocab_size=tok.vocab_size, context_length=16, image_size=32).eval()
    out = tmp_path_factory.mktemp("clip_onnx")
    export_clip(model, out, image_size=32, context_length=16)
    return model, tok, out


@pytest.fixture(scope="session")
def tiny_dino(tmp_path_factory):
    """(torch ViT, path of dino.onnx exported at 24x32)."""
    import torch
    from gautoao_plugins.models.export import export_dino
    from tiny_models import TinyViT

    torch.manual_seed(1)
    model = TinyViT(patch=4).eval()
    path = export_dino(model, tmp_path_factory.mktemp("dino_onnx") / "dino.onnx", (24, 32), 4, model.num_prefix_tokens)
    return model, path


@pytest.fixture(scope="session")
def tiny_sam(tmp_path_factory):
    """(torch Sam-like model, folder with sam_encoder.onnx + sam_decoder.onnx)."""
    import torch
    from gautoao_plugins.models.export import export_sam
    from tiny_models import TinySam

    torch.manual_seed(2)
    sam = TinySam(img_size=64, patch=8, dim=16).eval()
    out = tmp_path_factory.mktemp("sam_onnx")
    export_sam(sam, out)
    return sam, out


@pytest.fixture
def rgb():
    return np.random.default_rng(5).integers(0, 256, (45, 60, 3), dtype=np.uint8)


@pytest.fixture
def models_registry():
    import gautoao_plugins.models as models

    from gautoao_core.registry import Registry

    reg = Registry()
    reg.register_plugin(models, distribution="gautoao")
    return reg


@pytest.fixture(scope="session")
def hf_clip_dir(tmp_path_factory, bpe_file) -> Path:
    """A tiny CLIPModel checkpoint folder (save_pretrained + tokenizer + preprocessor_config.json)."""
    from hf_tiny import save_clip

    return save_clip(tmp_path_factory.mktemp("hf_clip"), bpe_file)


@pytest.fixture(scope="session")
def hf_dino_dir(tmp_path_factory) -> Path:
    """A tiny Dinov2Model checkpoint folder."""
    from hf_tiny import save_dino

    return save_dino(tmp_path_factory.mktemp("hf_dino"))


@pytest.fixture(scope="session")
def hf_sam_dir(tmp_path_factory) -> Path:
    """A tiny SamModel checkpoint folder (64x64 input)."""
    from hf_tiny import save_sam

    return save_sam(tmp_path_factory.mktemp("hf_sam"))


@pytest.fixture(scope="session")
def hf_sam2_dir(tmp_path_factory) -> Path:
    """A tiny Sam2Model checkpoint folder (128x128 input)."""
    from hf_tiny import save_sam2

    return save_sam2(tmp_path_factory.mktemp("hf_sam2"))
