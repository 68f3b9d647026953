"""hf-clip / hf-dino / hf-sam on tiny random transformers checkpoints, loaded through the plugins.

Every checkpoint is written by save_pretrained from a real transformers config (hf_tiny.py); the
plugins load it by its folder, exactly as they load a hub snapshot. The oracle of each parity test
is a direct transformers call on the same input arrays.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch
from gautoao_plugins.models import hf, hf_clip
from gautoao_plugins.models.clip_preprocess import mask_batch
from gautoao_plugins.models.dino import grid_size
from gautoao_plugins.models.sam import resized_shape, sam_input
from hf_tiny import SAM_SIZE, clip_tokenizer, save_clip, save_dino

from gautoao_core.errors import PluginError
from gautoao_core.masks import AmgOptions, DedupOptions
from gautoao_core.types import LEVELS, ImageInput, Prompts


def _masks(h: int, w: int, n: int = 5, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    m = np.zeros((n, h, w), bool)
    for k in range(n):
        y0, x0 = rng.integers(0, h // 2), rng.integers(0, w // 2)
        m[k, y0:y0 + rng.integers(3, h // 2), x0:x0 + rng.integers(3, w // 2)] = True
    return m


def _unit(x):
    return x / np.linalg.norm(x, axis=-1, keepdims=True)


def test_hf_clip_embeddings_match_transformers(hf_clip_dir, models_registry, rgb):
    from transformers import AutoTokenizer, CLIPModel

    ext = models_registry.create("feature_extractor", "hf-clip", {"model": str(hf_clip_dir), "batch_size": 2})
    masks = _masks(*rgb.shape[:2])
    emb = ext.embed_masks(ImageInput(rgb), masks)
    assert emb.shape == (5, 16) and emb.dtype == np.float32
    np.testing.assert_allclose(np.linalg.norm(emb, axis=1), 1.0, atol=1e-5)
    np.testing.assert_array_equal(emb, ext.embed_masks(ImageInput(rgb), masks))  # deterministic
    txt = ext.embed_text(["the mug handle", "a sunflower stem"])
    assert txt.shape == (2, ext.dim) and ext.dim == emb.shape[1] and txt.dtype == np.float32
    np.testing.assert_allclose(np.linalg.norm(txt, axis=1), 1.0, atol=1e-5)
    assert ext.embed_masks(ImageInput(rgb), masks[:0]).shape == (0, 16)

    model = CLIPModel.from_pretrained(hf_clip_dir).eval()
    tok = AutoTokenizer.from_pretrained(hf_clip_dir)
    x = torch.from_numpy(mask_batch(rgb, masks, 32, ext.mean, ext.std))
    with torch.no_grad():
        want_img = model.get_image_features(pixel_values=x).pooler_output.numpy()
        enc = tok(["the mug handle", "a sunflower stem"], padding="max_length", max_length=16, return_tensors="pt")
        want_txt = model.get_text_features(**enc).pooler_output.numpy()
    np.testing.assert_allclose(emb, _unit(want_img), atol=1e-5)
    np.testing.assert_allclose(txt, _unit(want_txt), atol=1e-5)


def test_hf_clip_text_matches_the_project_tokenizer(hf_clip_dir, bpe_file, models_registry):
    """The checkpoint's tokenizer and the BPE tokenizer clip-onnx uses give the same text embedding."""
    from transformers import CLIPModel

    _, ours = clip_tokenizer(bpe_file)
    ext = models_registry.create("feature_extractor", "hf-clip", {"model": str(hf_clip_dir)})
    model = CLIPModel.from_pretrained(hf_clip_dir).eval()
    with torch.no_grad():
        got = model.get_text_features(input_ids=torch.from_numpy(ours(["the robot holds the mug"], 16))).pooler_output
    np.testing.assert_allclose(ext.embed_text(["the robot holds the mug"]), _unit(got.numpy()), atol=1e-5)


def test_hf_clip_loads_siglip(tmp_path, bpe_file, models_registry, rgb):
    folder = save_clip(tmp_path / "siglip", bpe_file, model_type="siglip")
    ext = models_registry.create("feature_extractor", "hf-clip", {"model": str(folder)})
    assert ext.mean == (0.5, 0.5, 0.5) and ext.image_size == 32
    emb = ext.embed_masks(ImageInput(rgb), _masks(*rgb.shape[:2]))
    assert emb.shape == (5, 32) and ext.embed_text(["stem"]).shape == (1, 32)
    np.testing.assert_allclose(np.linalg.norm(emb, axis=1), 1.0, atol=1e-5)


def test_hf_clip_dtype_option(hf_clip_dir, models_registry, rgb):
    fp32 = models_registry.create("feature_extractor", "hf-clip", {"model": str(hf_clip_dir)})
    bf16 = models_registry.create("feature_extractor", "hf-clip", {"model": str(hf_clip_dir), "dtype": "bf16"})
    assert bf16.dtype == torch.bfloat16 and next(bf16.model.parameters()).dtype == torch.bfloat16
    masks = _masks(*rgb.shape[:2])
    a, b = fp32.embed_masks(ImageInput(rgb), masks), bf16.embed_masks(ImageInput(rgb), masks)
    assert b.dtype == np.float32 and not np.array_equal(a, b)
    assert np.min(np.sum(a * b, axis=1)) > 0.95  # same model, lower precision


@pytest.mark.parametrize("model_type", ["dinov2", "dinov2_with_registers", "dinov3_vit"])
def test_hf_dino_patch_features_match_transformers(model_type, tmp_path, models_registry, rgb):
    from transformers import AutoModel

    folder = save_dino(tmp_path / model_type, model_type)
    ext = models_registry.create("feature_extractor", "hf-dino", {"model": str(folder), "input_long_side": 40})
    gh, gw = (s // 4 for s in grid_size(*rgb.shape[:2], 40, 4))
    feat = ext.dense(ImageInput(rgb))
    assert feat.shape == (gh, gw, 32) == (gh, gw, ext.dim) and feat.dtype == np.float32
    np.testing.assert_array_equal(feat, ext.dense(ImageInput(rgb)))
    prefix = 1 if model_type == "dinov2" else 3
    assert ext.num_prefix == prefix
    model = AutoModel.from_pretrained(folder).eval()
    with torch.no_grad():
        tokens = model(pixel_values=torch.from_numpy(ext.input_for(rgb))).last_hidden_state[0].numpy()
    np.testing.assert_allclose(feat.reshape(-1, 32), tokens[prefix:], atol=1e-5)


@pytest.mark.parametrize("kind, name", [("feature_extractor", "hf-dino"), ("segmenter", "hf-sam")])
def test_bf16_runs_and_returns_float32(kind, name, hf_dino_dir, hf_sam_dir, models_registry, rgb):
    folder = hf_dino_dir if name == "hf-dino" else hf_sam_dir
    comp = models_registry.create(kind, name, {"model": str(folder), "dtype": "bf16"})
    assert next(comp.model.parameters()).dtype == torch.bfloat16
    if name == "hf-dino":
        ref = models_registry.create(kind, name, {"model": str(folder)})
        a, b = comp.dense(ImageInput(rgb)), ref.dense(ImageInput(rgb))
        assert a.dtype == np.float32 and np.mean(np.sum(_unit(a) * _unit(b), axis=-1)) > 0.95
    else:
        logits, iou = comp.mask_decoder(rgb)(np.array([[10.0, 10.0]], np.float32))
        assert logits.dtype == iou.dtype == np.float32 and logits.shape == (1, 3, *rgb.shape[:2])


def _amg() -> AmgOptions:
    # random weights: keep every non-empty output so that all three levels are exercised
    return AmgOptions(points_per_side=4, points_per_batch=5, pred_iou_thresh=0.0, stability_thresh=0.0, min_area=1,
                      stability_offset=0.01,
                      dedup=DedupOptions(score_thresh=0.0, iou_thresh=0.99, contain_thresh=1.0))


def test_hf_sam_automatic_masks_at_three_levels(hf_sam_dir, models_registry, rgb):
    seg = models_registry.create("segmenter", "hf-sam", {"model": str(hf_sam_dir), "amg": _amg().model_dump()})
    assert seg.img_size == SAM_SIZE
    ms = seg.segment(ImageInput(rgb))
    ms.validate(*rgb.shape[:2])
    assert set(ms.levels) == set(LEVELS)
    for lv in LEVELS:
        lm = ms.levels[lv]
        assert len(lm) > 0 and lm.masks.dtype == np.bool_ and lm.masks.shape[1:] == rgb.shape[:2]
        assert lm.scores.dtype == np.float32 and np.all(np.diff(lm.scores) <= 0)
    again = seg.segment(ImageInput(rgb))
    for lv in LEVELS:
        np.testing.assert_array_equal(ms.levels[lv].masks, again.levels[lv].masks)


@pytest.mark.parametrize("with_box", [False, True])
def test_hf_sam_prompted_masks_match_transformers(with_box, hf_sam_dir, models_registry, rgb):
    from transformers import SamImageProcessorPil, SamModel

    seg = models_registry.create("segmenter", "hf-sam", {"model": str(hf_sam_dir)})
    pts = np.array([[20.0, 15.0], [40.0, 30.0]], np.float32)
    box = np.array([5.0, 4.0, 50.0, 40.0], np.float32) if with_box else None
    got = seg.segment(ImageInput(rgb), Prompts(points=pts, point_labels=np.array([1, 0]), box=box))
    h, w = rgb.shape[:2]
    scale = SAM_SIZE / max(h, w)
    model = SamModel.from_pretrained(hf_sam_dir).eval()
    with torch.no_grad():
        emb = model.get_image_embeddings(torch.from_numpy(sam_input(rgb, SAM_SIZE)))
        np.testing.assert_allclose(seg.embedding(rgb).numpy(), emb.numpy(), atol=1e-5)
        out = model(image_embeddings=emb, input_points=torch.from_numpy(pts * scale)[None, None],
                    input_labels=torch.tensor([[[1, 0]]]),
                    input_boxes=None if box is None else torch.from_numpy(box * scale)[None, None],
                    multimask_output=True)
    want = SamImageProcessorPil().post_process_masks(out.pred_masks, [(h, w)], [resized_shape(h, w, SAM_SIZE)],
                                                     pad_size={"height": SAM_SIZE, "width": SAM_SIZE})[0][0].numpy()
    for k, lv in enumerate(LEVELS):
        mismatch = np.mean(got.levels[lv].masks[0] != want[k])
        assert mismatch < 1e-3  # bilinear resizes of the same logits; only ties at 0 may differ


def test_missing_and_wrong_checkpoints_are_named(hf_dino_dir, tmp_path, models_registry):
    with pytest.raises(PluginError, match=r"hf download nobody-gautoao/no-such-model.*allow_download"):
        models_registry.create("feature_extractor", "hf-clip", {"model": "nobody-gautoao/no-such-model"})
    with pytest.raises(PluginError, match="no checkpoint at"):
        models_registry.create("segmenter", "hf-sam", {"model": str(tmp_path / "absent")})
    with pytest.raises(PluginError, match=r"holds a 'dinov2' checkpoint .*hf-clip loads clip \(CLIPModel\)"):
        models_registry.create("feature_extractor", "hf-clip", {"model": str(hf_dino_dir)})
    with pytest.raises(PluginError, match="holds a 'dinov2' checkpoint"):
        models_registry.create("segmenter", "hf-sam", {"model": str(hf_dino_dir)})


def test_cuda_without_a_gpu_is_refused(hf_dino_dir, models_registry):
    if torch.cuda.is_available():
        pytest.skip("a CUDA GPU is present")
    with pytest.raises(PluginError, match="no CUDA GPU"):
        models_registry.create("feature_extractor", "hf-dino", {"model": str(hf_dino_dir), "device": "cuda"})


def test_plugins_list_hf_usable_and_torchvision_alternatives(models_registry):
    from gautoao_core.commands.plugins import rows

    table = {r["name"]: r for r in rows(models_registry)}
    assert all(table[n]["available"] for n in ("hf-clip", "hf-dino", "hf-sam"))
    for torch_name, alt in (("open-clip", "hf-clip"), ("dino-torch", "hf-dino"), ("sam-torch", "hf-sam")):
        if not table[torch_name]["available"]:
            assert "torchvision" in table[torch_name]["reason"] and f"'{alt}'" in table[torch_name]["reason"]


def test_check_with_options_looks_at_the_checkpoint(hf_clip_dir, hf_dino_dir):
    assert hf_clip.check_hf_clip(hf_clip.HfClipOptions(model=str(hf_clip_dir))) is None
    assert "holds a 'dinov2'" in hf_clip.check_hf_clip(hf_clip.HfClipOptions(model=str(hf_dino_dir)))
    assert "hf download" in hf_clip.check_hf_clip(hf_clip.HfClipOptions(model="nobody-gautoao/x"))
    assert hf_clip.check_hf_clip(hf_clip.HfClipOptions(model="nobody-gautoao/x", allow_download=True)) is None
    assert hf.fetch_command("a/b") == "hf download a/b"


def test_hf_plugins_pass_the_contract_kit(hf_clip_dir, hf_dino_dir, hf_sam_dir, models_registry):
    from gautoao_core import testing as kit

    kit.check_feature_extractor(models_registry.create("feature_extractor", "hf-clip", {"model": str(hf_clip_dir)}))
    # patch 4 in the tiny model: a long side of 64 keeps the patch grid within the kit's 64x48 image
    kit.check_feature_extractor(models_registry.create("feature_extractor", "hf-dino",
                                                       {"model": str(hf_dino_dir), "input_long_side": 64}))
    kit.check_segmenter(models_registry.create("segmenter", "hf-sam", {"model": str(hf_sam_dir), "amg": _amg().model_dump()}))
