"""`gautoao bench models --quick`: the per-frame breakdown runs end to end (tiny configs)."""

from __future__ import annotations

import json

import pytest

from gautoao_core.cli import main


@pytest.mark.slow
def test_bench_models_quick_reports_every_stage(capsys):
    assert main(["bench", "models", "--quick", "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    cpu = rows[0]
    assert cpu["device"] == "cpu" and cpu["quick"] is True and cpu["size"] == "640x480"
    stages = ["sam_embed", "sam_prompted", "sam_amg", "clip_3_masks", "clip_masks", "dino"]
    assert all(cpu[k] > 0 and cpu[k + "_cpu"] > 0 for k in stages)
    assert cpu["prompted_total"] == pytest.approx(cpu["sam_embed"] + cpu["sam_prompted"] + cpu["clip_3_masks"]
                                                  + cpu["dino"], abs=2e-3)


def test_real_configs_have_the_real_sizes():
    from gautoao_plugins.models.hf_bench import real_configs

    cfg = real_configs()
    v = cfg["clip"].vision_config
    assert (v.hidden_size, v.num_hidden_layers, v.patch_size, v.image_size, cfg["clip"].projection_dim) == (768, 12, 16, 224, 512)
    d = cfg["dino"]
    assert (d.hidden_size, d.num_hidden_layers, d.num_attention_heads, d.patch_size) == (384, 12, 6, 14)
    s = cfg["sam"].vision_config
    assert (s.hidden_size, s.num_hidden_layers, s.image_size, list(s.global_attn_indexes), s.output_channels) == (
        768, 12, 1024, [2, 5, 8, 11], 256)


@pytest.mark.parametrize("arch, width, mlp", [("slimsam-50", 384, 1536), ("slimsam-77", 168, 696)])
def test_slimsam_configs_change_only_the_widths(arch, width, mlp):
    from gautoao_plugins.models.hf_bench import real_configs

    base, slim = real_configs()["sam"].vision_config, real_configs(sam=arch)["sam"].vision_config
    assert (slim.hidden_size, slim.mlp_dim) == (width, mlp)
    same = ("num_hidden_layers", "num_attention_heads", "image_size", "patch_size", "window_size", "output_channels",
            "global_attn_indexes")
    assert [getattr(slim, k) for k in same] == [getattr(base, k) for k in same]


def test_unknown_sam_architecture_is_a_config_error():
    from gautoao_plugins.models.hf_bench import real_configs

    from gautoao_core.errors import ConfigError

    with pytest.raises(ConfigError, match="slimsam-77"):
        real_configs(sam="vit-h")


def test_bench_models_sam_option_reaches_run(monkeypatch, capsys):
    import gautoao_plugins.models.benchmark as bench

    seen = {}
    monkeypatch.setattr(bench, "run", lambda json=False, quick=False, sam="vit-b", sam_attention="auto":
                        seen.update(sam=sam, quick=quick, sam_attention=sam_attention) or [])
    assert main(["bench", "models", "--quick", "--sam", "slimsam-77"]) == 0
    assert seen == {"sam": "slimsam-77", "quick": True, "sam_attention": "auto"}
    assert main(["bench", "models", "--quick", "--sam-attention", "transformers"]) == 0
    assert seen["sam_attention"] == "transformers"
    hb = __import__("gautoao_plugins.models.hf_bench", fromlist=["x"])
    assert set(bench.SAM_CHOICES) == set(hb.SAM_ARCHS) | set(hb.SAM2_ARCHS)
    with pytest.raises(SystemExit):
        main(["bench", "models", "--sam", "vit-h"])
    assert "invalid choice" in capsys.readouterr().err


def test_bench_models_on_cuda_without_a_gpu_is_refused(capsys):
    import torch

    if torch.cuda.is_available():  # a GPU machine times it instead (scripts/gpu_check.sh)
        assert main(["bench", "models", "--quick", "--device", "cuda", "--json"]) == 0
        return
    assert main(["bench", "models", "--quick", "--device", "cuda"]) == 2
    assert "torch sees no CUDA GPU" in capsys.readouterr().err


def test_a_device_stage_is_timed_whole():
    """bench_frame waits for the device before and after each stage (sync), so an embedding that
    stays on the GPU is not timed as queued work only."""
    from gautoao_plugins.models import hf_bench
    from gautoao_plugins.models.benchmark import frame

    from gautoao_core.benchmarks.dedup import synthetic_masks
    from gautoao_core.masks import AmgOptions

    clip, dino, seg = hf_bench.build(quick=True, amg=AmgOptions(points_per_side=2))
    image = frame(48, 64)
    masks, _ = synthetic_masks(3, 48, 64)
    calls = []
    out = hf_bench.bench_frame(image, masks, clip, dino, seg, amg=False, sync=lambda: calls.append(1))
    timed = [k for k in out if not k.endswith("_cpu")]
    assert len(calls) == 2 * len(timed) and "sam_embed" in timed


def test_sam2_configs_have_the_hiera_sizes():
    from gautoao_plugins.models.hf_bench import real_configs

    sizes = {}
    for arch in ("sam2-tiny", "sam2-small", "sam2-base-plus"):
        b = real_configs(sam=arch)["sam"].vision_config.backbone_config
        sizes[arch] = (b.blocks_per_stage, b.embed_dim_per_stage, b.global_attention_blocks, b.image_size)
    assert sizes["sam2-tiny"] == ([1, 2, 7, 2], [96, 192, 384, 768], [5, 7, 9], [1024, 1024])
    assert sizes["sam2-small"] == ([1, 2, 11, 2], [96, 192, 384, 768], [7, 10, 13], [1024, 1024])
    assert sizes["sam2-base-plus"] == ([2, 3, 16, 3], [112, 224, 448, 896], [12, 16, 20], [1024, 1024])


@pytest.mark.slow
def test_bench_models_quick_runs_a_sam2_encoder(capsys):
    assert main(["bench", "models", "--quick", "--sam", "sam2-tiny", "--device", "cpu", "--json"]) == 0
    row = json.loads(capsys.readouterr().out)[0]
    assert row["sam"] == "sam2-tiny" and row["sam_checkpoint"] == "facebook/sam2-hiera-tiny-hf"
    assert row["sam_embed"] > 0 and row["prompted_total"] > row["sam_embed"]
