"""`gautoao export`: the INRIA output folder and the .splat file, read back the way their viewers read them."""

from __future__ import annotations

import ast
import json
import re

import numpy as np
import pytest

from gautoao_core.cli import main
from gautoao_core.query.answer import OBJECT_RGB, OTHER_RGB, PART_RGB, write_points_ply
from gautoao_core.query.result import RESULT_FILE, AnswerSource, Counts, ResultRecord
from gautoao_core.reconstruct.gaussians import C0, GaussianModel
from gautoao_core.reconstruct.scene import save_scene

N = 300


def _look_at(eye: np.ndarray) -> np.ndarray:
    """T_E_C of an OpenCV camera at ``eye`` looking at the origin (y down ~ -z of E)."""
    z = -eye / np.linalg.norm(eye)
    x = np.cross(z, [0.0, 0.0, -1.0])
    x /= np.linalg.norm(x)
    T = np.eye(4)
    T[:3, :3] = np.stack([x, np.cross(z, x), z], 1)
    T[:3, 3] = eye
    return T


@pytest.fixture
def run_dir(tmp_path):
    r = np.random.default_rng(3)
    f = np.float32
    model = GaussianModel(r.normal(0, 0.05, (N, 3)).astype(f), r.normal(size=(N, 4)).astype(f),
                          r.normal(-5, 0.7, (N, 3)).astype(f), r.normal(size=N).astype(f),
                          r.normal(0, 1.2, (N, 3)).astype(f), r.normal(size=(N, 3, 3)).astype(f))
    cams = [_look_at(np.array([0.4 * np.cos(a), 0.4 * np.sin(a), 0.1])) for a in (0.0, 1.0, 2.5)]
    meta = {"frames_used": ["images/00000.png", "images/00004.png", "images/00009.png"],
            "T_E_C": [T.tolist() for T in cams], "capture": str(tmp_path / "run" / "capture"),
            "intrinsics": {"width": 640, "height": 480, "fx": 600.0, "fy": 601.0, "cx": 320.0, "cy": 240.0},
            "fit": {"steps": 700}}
    run = tmp_path / "run"
    save_scene(run / "scene", model, None, meta)
    # an answer of the query stage: part.ply marks the part's Gaussians
    d = run / "results" / "put-it-into-the-vase"
    d.mkdir(parents=True)
    cols = np.full((N, 3), OTHER_RGB, np.uint8)
    cols[:120] = OBJECT_RGB
    cols[10:50] = PART_RGB
    write_points_ply(d / "part.ply", model.means, cols)
    ResultRecord(object="a bouquet", task="put it into the vase", part="stem", part_source="given", part_raw="stem",
                 mode="gautoao", level="subpart", T_E_O=np.eye(4).tolist(), T_W_O=None, extents_m=[0.1, 0.1, 0.1],
                 confidence=0.5, counts=Counts(gaussians=N, object=120, part=40), timings_s={}, query_info={}, pose={},
                 source=AnswerSource(path=None, frames=len(cams)), versions={}).write(d / RESULT_FILE)
    return run, model, cams


def _read_inria_ply(path):
    """The INRIA viewers' reader: SH degree from the header's f_rest count, then a fixed count of
    floats per vertex (3 xyz, 3 normal, 3 dc, 3 (K - 1) rest, opacity, 3 scale, 4 rot), names unused."""
    data = path.read_bytes()
    end = data.index(b"end_header\n")
    head = data[:end].decode().splitlines()
    n = int(head[2].split()[2])
    n_rest = sum(ln.startswith("property float f_rest_") for ln in head)
    degree = int(round(np.sqrt(n_rest / 3 + 1))) - 1
    per = 3 + 3 + 3 + 3 * ((degree + 1) ** 2 - 1) + 1 + 3 + 4
    body = data[end + len(b"end_header\n"):]
    assert len(body) == n * per * 4
    return degree, np.frombuffer(body, "<f4").reshape(n, per)


def test_inria_export_is_the_inria_output_layout(run_dir, capsys):
    run, model, cams = run_dir
    assert main(["export", str(run), "--format", "inria"]) == 0
    out = run / "export" / "inria"
    assert str(out / "point_cloud" / "iteration_700" / "point_cloud.ply") in capsys.readouterr().out
    degree, v = _read_inria_ply(out / "point_cloud" / "iteration_700" / "point_cloud.ply")
    assert degree == 3 and v.shape == (N, 62)
    np.testing.assert_array_equal(v[:, 0:3], model.means)
    np.testing.assert_array_equal(v[:, 6:9], model.sh0)
    rest = v[:, 9:54].reshape(N, 3, 15)  # channel-major, as INRIA stores f_rest
    np.testing.assert_array_equal(rest[:, :, :3], model.sh_rest.transpose(0, 2, 1))
    assert not rest[:, :, 3:].any()  # degrees 2 and 3 padded with zeros
    np.testing.assert_array_equal(v[:, 54], model.logit_opacities)
    np.testing.assert_array_equal(v[:, 55:58], model.log_scales)
    np.testing.assert_array_equal(v[:, 58:62], model.quats)

    entries = json.loads((out / "cameras.json").read_text())
    assert [e["img_name"] for e in entries] == ["00000", "00004", "00009"]
    for e, T in zip(entries, cams, strict=True):
        assert set(e) == {"id", "img_name", "width", "height", "position", "rotation", "fx", "fy"}
        assert (e["width"], e["height"], e["fx"], e["fy"]) == (640, 480, 600.0, 601.0)
        # INRIA's loader: the entry is camera-to-world; world-to-camera is its inverse
        c2w = np.eye(4)
        c2w[:3, :3], c2w[:3, 3] = np.asarray(e["rotation"]), np.asarray(e["position"])
        w2c = np.linalg.inv(c2w)
        p = w2c[:3, :3] @ np.zeros(3) + w2c[:3, 3]  # the object's centre is in front of every camera
        assert p[2] == pytest.approx(np.linalg.norm(T[:3, 3])) and np.allclose(p[:2], 0, atol=1e-9)
    cfg = (out / "cfg_args").read_text()
    m = re.fullmatch(r"Namespace\((.*)\)", cfg)
    assert m is not None
    kw = {k: ast.literal_eval(v) for k, v in re.findall(r"(\w+)=('[^']*'|[^,]+)", m.group(1))}
    assert kw["sh_degree"] == 3 and kw["source_path"] == str(run / "capture") and kw["model_path"] == str(out.resolve())


def _decode_splat(path):
    data = path.read_bytes()
    assert len(data) % 32 == 0
    n = len(data) // 32
    rec = np.frombuffer(data, np.uint8).reshape(n, 32)
    pos = rec[:, 0:12].copy().view("<f4")
    scale = rec[:, 12:24].copy().view("<f4")
    rgba = rec[:, 24:28].astype(np.float64) / 255
    quat = (rec[:, 28:32].astype(np.float64) - 128) / 128
    return pos, scale, rgba, quat


def _check_splat(path, model):
    pos, scale, rgba, quat = _decode_splat(path)
    assert len(pos) == len(model)
    # each record back to its Gaussian by its exact position
    where = {p.tobytes(): i for i, p in enumerate(model.means)}
    idx = np.array([where[p.tobytes()] for p in pos])
    assert sorted(idx) == list(range(len(model)))
    np.testing.assert_allclose(scale, np.exp(model.log_scales[idx]), rtol=1e-6)
    alpha = 1 / (1 + np.exp(-model.logit_opacities[idx].astype(np.float64)))
    colour = np.clip(np.concatenate([0.5 + C0 * model.sh0[idx], alpha[:, None]], 1), 0, 1)
    assert np.abs(rgba - colour).max() <= 1 / 255 + 1e-9
    q = model.quats[idx] / np.linalg.norm(model.quats[idx], axis=1, keepdims=True)
    assert np.abs(quat - np.clip(q, -1, 127 / 128)).max() <= 1 / 128 + 1e-9
    importance = np.exp(model.log_scales[idx].astype(np.float64).sum(1)) * alpha
    assert (np.diff(importance) <= 0).all()  # largest volume x opacity first, as the web viewer expects


def test_splat_export_decodes_to_the_scene_within_quantisation(run_dir, capsys):
    run, model, _ = run_dir
    assert main(["export", str(run), "--format", "splat"]) == 0
    _check_splat(run / "export" / "scene.splat", model)


def test_part_export_keeps_only_the_answer_gaussians(run_dir, tmp_path):
    run, model, _ = run_dir
    sub = GaussianModel(**{k: v[10:50] for k, v in model.arrays().items()})
    assert main(["export", str(run), "--format", "splat", "--part", "stem", "--out", str(tmp_path / "o")]) == 0
    _check_splat(tmp_path / "o" / "put-it-into-the-vase.splat", sub)
    assert main(["export", str(run), "--format", "inria", "--part", "put-it-into-the-vase"]) == 0
    _, v = _read_inria_ply(run / "export" / "inria-put-it-into-the-vase" / "point_cloud" / "iteration_700" / "point_cloud.ply")
    np.testing.assert_array_equal(v[:, 0:3], sub.means)


def test_errors_exit_2_with_the_fix(run_dir, tmp_path, capsys):
    run, _, _ = run_dir
    assert main(["export", str(tmp_path / "nowhere")]) == 2
    assert "point_cloud.ply is missing" in capsys.readouterr().err
    assert main(["export", str(run), "--part", "handle"]) == 2
    err = capsys.readouterr().err
    assert "no answer" in err and "'stem' (put-it-into-the-vase)" in err and "gautoao query" in err
    ply = (run / "scene" / "point_cloud.ply").read_bytes()
    (run / "scene" / "point_cloud.ply").write_bytes(ply[:ply.index(b"end_header\n") + 100])
    assert main(["export", str(run)]) == 2
    assert "truncated" in capsys.readouterr().err


def test_a_fitted_scene_exports_and_reads_back(built_scene, tiny_run, tmp_path):
    """The reconstruct stage's own scene (SH degree as configured, fitted highlight and normals)."""
    from gautoao_core.reconstruct.scene import load_scene

    model = load_scene(tiny_run / "scene").model
    assert main(["export", str(tiny_run), "--format", "inria", "--out", str(tmp_path / "inria")]) == 0
    ply = next((tmp_path / "inria" / "point_cloud").glob("iteration_*/point_cloud.ply"))
    assert ply.parent.name == "iteration_80"
    degree, v = _read_inria_ply(ply)
    assert degree == 3
    np.testing.assert_array_equal(v[:, 0:3], model.means)
    np.testing.assert_array_equal(v[:, 58:62], model.quats)
    assert len(json.loads((tmp_path / "inria" / "cameras.json").read_text())) == 9
    assert main(["export", str(tiny_run), "--format", "splat", "--out", str(tmp_path)]) == 0
    _check_splat(tmp_path / "scene.splat", model)
