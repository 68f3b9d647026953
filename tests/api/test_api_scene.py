"""The Python API on a built simulated run: Scene.load, Scene.answer, save, errors, and the CLI
`gautoao query` and `gautoao bench query` going through it."""

import json

import numpy as np
import pytest

from gautoao_core import Answer, GautoaoError, Scene
from gautoao_core.errors import ConfigError, ShapeError

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def scene(built_run):
    return Scene.load(built_run)


def _files(folder):
    return sorted(str(p.relative_to(folder)) for p in folder.rglob("*"))


def test_answer_is_typed_and_writes_nothing(scene, built_run):
    before = _files(built_run)
    ans = scene.answer("a bouquet of sunflowers", "put it into the vase")
    assert _files(built_run) == before
    assert isinstance(ans, Answer) and ans.part == "stems" and ans.part_source == "expert"
    n = len(scene)
    assert ans.relevancy.shape == (n,) and ans.indices.dtype.kind == "i" and 0 < len(ans.indices) < n
    assert set(ans.indices) <= set(ans.object_indices)
    assert ans.T_W_O is None  # no arm pose given
    R = ans.T_E_O[:3, :3]
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-9)
    # the origin is the relevancy-weighted centroid of the part's Gaussians
    w = ans.relevancy[ans.indices].astype(np.float64)
    c = (scene.gaussians.means[ans.indices] * w[:, None]).sum(0) / w.sum()
    np.testing.assert_allclose(ans.T_E_O[:3, 3], c, atol=1e-5)
    assert ans.extents.shape == (3,) and np.all(ans.extents > 0) and 0 < ans.confidence <= 1
    assert set(ans.timings) == {"select_s", "query_s", "pose_s", "total_s"}
    with pytest.raises(AttributeError):
        ans.part = "other"  # frozen


def test_live_pose_gives_T_W_O(scene):
    T_W_E = np.eye(4)
    T_W_E[:3, :3] = [[0, -1, 0], [1, 0, 0], [0, 0, 1]]
    T_W_E[:3, 3] = [0.3, -0.1, 0.4]
    ans = scene.answer(None, "enjoy it", T_W_E=T_W_E)
    assert ans.object == scene.description and ans.part == "blossoms"
    np.testing.assert_allclose(ans.T_W_O, T_W_E @ ans.T_E_O)
    forced = scene.answer(None, "enjoy it", part="leaves")
    assert forced.part == "leaves" and forced.part_source == "given"
    assert not np.array_equal(forced.indices, ans.indices)


def test_errors_are_the_projects(scene, tmp_path):
    with pytest.raises(ShapeError, match="T_W_E"):
        scene.answer(None, "enjoy it", T_W_E=np.eye(3))
    with pytest.raises(GautoaoError, match="task is empty"):
        scene.answer(None, "  ")
    with pytest.raises(GautoaoError, match="no such run folder"):
        Scene.load(tmp_path / "nope")
    with pytest.raises(GautoaoError, match="no built scene"):
        Scene.load(tmp_path)
    with pytest.raises(ConfigError):
        Scene.load(scene.run_dir, overrides=["query.mode=fastest"])


def test_save_and_out_write_the_result_folder(scene, tmp_path):
    ans = scene.answer(None, "enjoy it", out=tmp_path / "a")
    saved = json.loads((tmp_path / "a" / "result.json").read_text())
    assert saved["part"] == ans.part and np.allclose(saved["T_E_O"], ans.T_E_O)
    assert (tmp_path / "a" / "part.ply").exists() and saved["heatmaps"] == ["heatmap_0.png"]
    assert (tmp_path / "a" / "selection_log.jsonl").exists()
    scene.save(ans, tmp_path / "b")
    assert json.loads((tmp_path / "b" / "result.json").read_text())["counts"] == saved["counts"]


def test_cli_query_goes_through_the_api(scene, built_run, tmp_path, capsys):
    from gautoao_core.cli import main

    assert main(["query", str(built_run), "--task", "put it into the vase", "--json", "--out", str(tmp_path)]) == 0
    cli = json.loads(capsys.readouterr().out)[0]
    api = scene.answer(None, "put it into the vase")
    assert cli["part"] == api.part == "stems"
    np.testing.assert_allclose(cli["T_E_O"], api.T_E_O, atol=1e-9)
    assert (tmp_path / "results" / "put-it-into-the-vase" / "result.json").exists()
    assert main(["query", str(tmp_path / "missing"), "--task", "x"]) == 2


def test_compressed_features_keep_the_relevancy(built_run):
    from gautoao_core.query.relevancy import CANONICAL_NEGATIVES, relevancy

    full = Scene.load(built_run, compress_tolerance=0)
    small = Scene.load(built_run)
    basis = small.gaussians.clip_basis
    assert full.gaussians.clip_basis is None and basis is not None and basis.dim < 512 and basis.retained >= 1 - 1e-5
    emb = full.context.clip.embed_text(["blossoms", *CANONICAL_NEGATIVES])
    for lv, feats in full.gaussians.clip.items():
        r_full = relevancy(feats, emb[0], emb[1:])
        r_small = relevancy(small.gaussians.clip[lv], small.gaussians.text(emb[:1])[0], small.gaussians.text(emb[1:]))
        np.testing.assert_allclose(r_small, r_full, atol=5e-3)
    a, b = full.answer(None, "enjoy it"), small.answer(None, "enjoy it")
    assert a.part == b.part
    overlap = len(np.intersect1d(a.indices, b.indices)) / len(np.union1d(a.indices, b.indices))
    assert overlap > 0.95


def test_bench_query_measures_through_the_api(capsys):
    from gautoao_core.cli import main

    assert main(["bench", "query", "--quick", "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    by_mode = {r["mode"]: r for r in rows if r["mode"] in ("gautoao", "langsplat")}
    for r in by_mode.values():
        assert r["queries"] == 4 and 0 < r["seconds"] <= r["p90_s"] and r["cpu_s"] > 0 and len(r["load_average"]) == 3
    # the synthetic knife: cutting tasks find the blade, the part above z = 14 cm
    assert by_mode["gautoao"]["part"] == "blade" and by_mode["gautoao"]["part_gaussians"] > 0
    assert rows[0]["clip_dim"] is not None and rows[0]["clip_dim"] < 512
