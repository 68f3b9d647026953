"""Scene files: standard 3DGS PLY, features sidecar, bit-identical reload, storage sizes."""

from __future__ import annotations

import numpy as np
import pytest

from gautoao_core.errors import GautoaoError
from gautoao_core.reconstruct.gaussians import GaussianModel
from gautoao_core.reconstruct.scene import (
    PLY_FIELDS,
    SPEC_FIELDS,
    bytes_per_gaussian,
    feature_arrays,
    load_scene,
    ply_bytes,
    read_ply,
    save_scene,
    splatter_for_scene,
)


def _model(n: int, seed: int = 0, sh_degree: int = 1) -> GaussianModel:
    r = np.random.default_rng(seed)
    f = np.float32
    return GaussianModel(r.normal(size=(n, 3)).astype(f), r.normal(size=(n, 4)).astype(f),
                         r.normal(-4, 1, (n, 3)).astype(f), r.normal(size=n).astype(f), r.normal(size=(n, 3)).astype(f),
                         r.normal(size=(n, (sh_degree + 1) ** 2 - 1, 3)).astype(f))


def _features(n: int, seed: int = 1) -> dict[str, np.ndarray]:
    r = np.random.default_rng(seed)
    out = {f"clip_{lv}": r.normal(size=(n, 512)).astype(np.float32) for lv in ("subpart", "part", "whole")}
    out["dino"] = r.normal(size=(n, 384)).astype(np.float32)
    return out


def test_ply_header_is_the_3dgs_layout():
    data = ply_bytes(_model(3, sh_degree=0))
    head = data[: data.index(b"end_header\n")].decode().splitlines()
    assert head[:3] == ["ply", "format binary_little_endian 1.0", "element vertex 3"]
    # exactly the INRIA attributes in the INRIA order: nothing project-specific
    assert [ln.split()[-1] for ln in head[3:]] == PLY_FIELDS
    assert len(data) - data.index(b"end_header\n") - len(b"end_header\n") == 3 * 17 * 4


def _inria_read(data: bytes) -> tuple[int, np.ndarray]:
    """A reader in the INRIA viewers' way: the SH degree from the f_rest count, then a fixed
    (3 + 3 + 3 + 3 * (K - 1) + 1 + 3 + 4) floats per vertex; the property names are not used."""
    end = data.index(b"end_header\n")
    head = data[:end].decode().splitlines()
    n = int(next(ln.split()[2] for ln in head if ln.startswith("element vertex")))
    n_rest = sum("f_rest_" in ln for ln in head)
    per = 3 + 3 + 3 + n_rest + 1 + 3 + 4
    return n_rest, np.frombuffer(data[end + len(b"end_header\n"):], "<f4").reshape(n, per)


def test_a_fixed_float_count_reader_gets_every_vertex_of_the_default_ply():
    m = _model(40, sh_degree=1)
    n_rest, v = _inria_read(ply_bytes(m))
    assert n_rest == 9
    np.testing.assert_array_equal(v[:, 0:3], m.means)
    np.testing.assert_array_equal(v[:, 6:9], m.sh0)
    np.testing.assert_array_equal(v[:, 9:18], m.sh_rest.transpose(0, 2, 1).reshape(40, 9))
    np.testing.assert_array_equal(v[:, 18], m.logit_opacities)
    np.testing.assert_array_equal(v[:, 19:22], m.log_scales)
    np.testing.assert_array_equal(v[:, 22:26], m.quats)  # the last vertex too: nothing misaligns


def test_extras_live_beside_the_ply_and_reload_bit_identically(tmp_path):
    m = _model(33, sh_degree=1)
    m.specular = np.random.default_rng(5).normal(size=(33, 2)).astype(np.float32)
    save_scene(tmp_path, m, None, {})
    assert b"spec" not in (tmp_path / "point_cloud.ply").read_bytes()[:2000]
    with np.load(tmp_path / "extras.npz", allow_pickle=False) as z:
        assert z.files == ["specular"]
    back = load_scene(tmp_path).model
    for k, v in m.arrays().items():
        got = getattr(back, k)
        assert got.dtype == v.dtype and got.shape == v.shape and got.tobytes() == v.tobytes(), k


def test_old_scenes_with_spec_in_the_ply_still_load(tmp_path):
    """Scenes written before extras.npz carried spec_* after rot_3 in the PLY."""
    m = _model(6, sh_degree=1)
    m.specular = np.random.default_rng(2).normal(size=(6, 2)).astype(np.float32)
    fields = [ln.split()[-1] for ln in ply_bytes(m).split(b"end_header")[0].decode().splitlines()[3:]] + SPEC_FIELDS
    rec = np.zeros(6, np.dtype([(f, "<f4") for f in fields]))
    rest = m.sh_rest.transpose(0, 2, 1).reshape(6, -1)
    cols = {"x": m.means[:, 0], "y": m.means[:, 1], "z": m.means[:, 2], "opacity": m.logit_opacities,
            **{f"f_rest_{i}": rest[:, i] for i in range(9)}, **{f"f_dc_{i}": m.sh0[:, i] for i in range(3)},
            **{f"scale_{i}": m.log_scales[:, i] for i in range(3)}, **{f"rot_{i}": m.quats[:, i] for i in range(4)},
            "spec_strength": m.specular[:, 0], "spec_shininess": m.specular[:, 1]}
    for k, v in cols.items():
        rec[k] = v
    head = "ply\nformat binary_little_endian 1.0\nelement vertex 6\n" + "".join(f"property float {f}\n" for f in fields)
    (tmp_path / "point_cloud.ply").write_bytes((head + "end_header\n").encode() + rec.tobytes())
    back = load_scene(tmp_path).model
    for k, v in m.arrays().items():
        assert getattr(back, k).tobytes() == v.tobytes(), k


def test_mismatched_extras_are_reported(tmp_path):
    save_scene(tmp_path, _model(10), None, {})
    save_scene(tmp_path / "other", _model(11), None, {})
    (tmp_path / "extras.npz").write_bytes((tmp_path / "other" / "extras.npz").read_bytes())
    with pytest.raises(GautoaoError, match="different runs"):
        load_scene(tmp_path)


def test_save_load_is_bit_identical_and_byte_stable(tmp_path):
    m, feats = _model(257), _features(257)
    w = {k: np.abs(v[:, 0]) for k, v in feats.items()}
    arrays = feature_arrays(feats, w)
    save_scene(tmp_path / "a", m, arrays, {"n_gaussians": 257})
    s = load_scene(tmp_path / "a")
    for k, v in m.arrays().items():
        assert getattr(s.model, k).tobytes() == v.tobytes(), k
    assert set(s.features.raw) == set(arrays)
    for k, v in arrays.items():
        assert s.features.raw[k].dtype == v.dtype and s.features.raw[k].tobytes() == v.tobytes(), k
    np.testing.assert_array_equal(s.features["dino"], feats["dino"].astype(np.float16).astype(np.float32))
    # Saving what was loaded reproduces the files byte for byte.
    save_scene(tmp_path / "b", s.model, dict(s.features.raw), s.meta)
    for name in ("point_cloud.ply", "extras.npz", "features.npz", "meta.json"):
        assert (tmp_path / "a" / name).read_bytes() == (tmp_path / "b" / name).read_bytes(), name


def test_pca_storage_decodes_close_and_is_smaller(tmp_path):
    n = 400
    r = np.random.default_rng(0)
    low = r.normal(size=(n, 8)) @ r.normal(size=(8, 512))  # rank-8 features: 16 components are exact
    feats = {"clip_part": low.astype(np.float32)}
    full = feature_arrays(feats)
    pca = feature_arrays(feats, storage="pca", pca_dim=16)
    assert bytes_per_gaussian(pca, n)["features"] == 16 * 2 < bytes_per_gaussian(full, n)["features"] == 512 * 2
    save_scene(tmp_path, _model(n), pca, {})
    dec = load_scene(tmp_path).features["clip_part"]
    assert np.abs(dec - feats["clip_part"]).max() < 2e-2 * np.abs(feats["clip_part"]).max()


def test_a_100k_model_with_all_features_fits_in_500_mb():
    n = 1000
    bpg = bytes_per_gaussian(feature_arrays(_features(n), {k: np.ones(n, np.float32) for k in _features(n)}), n)
    assert (bpg["ply"] + bpg["features"]) * 100_000 < 500e6


def test_sh1_is_written_as_inria_f_rest():
    m = _model(2, sh_degree=1)
    data = ply_bytes(m)
    head = data[: data.index(b"end_header\n")].decode()
    assert "f_rest_8" in head and "f_rest_9" not in head
    rec = np.frombuffer(data[data.index(b"end_header\n") + 11:], np.dtype([(f, "<f4") for f in
                        [ln.split()[-1] for ln in head.splitlines()[3:]]]))
    # f_rest_3 = channel 1 (green), coefficient 0
    assert rec["f_rest_3"][1] == m.sh_rest[1, 0, 1] and rec["f_rest_2"][0] == m.sh_rest[0, 2, 0]


def test_reader_accepts_inria_ply_with_extra_properties(tmp_path):
    m = _model(5, sh_degree=0)
    fields = PLY_FIELDS[:9] + ["f_extra"] + PLY_FIELDS[9:]
    dt = np.dtype([(f, "<f4") for f in fields])
    rec = np.zeros(5, dt)
    for i, a in enumerate("xyz"):
        rec[a] = m.means[:, i]
    for i in range(3):
        rec[f"f_dc_{i}"], rec[f"scale_{i}"] = m.sh0[:, i], m.log_scales[:, i]
    for i in range(4):
        rec[f"rot_{i}"] = m.quats[:, i]
    rec["opacity"] = m.logit_opacities
    head = "ply\nformat binary_little_endian 1.0\nelement vertex 5\n" + "".join(f"property float {f}\n" for f in fields)
    (tmp_path / "x.ply").write_bytes((head + "end_header\n").encode() + rec.tobytes())
    got = read_ply(tmp_path / "x.ply")
    for k, v in m.arrays().items():
        np.testing.assert_array_equal(getattr(got, k), v)
    assert got.sh_degree == 0


def test_mismatched_sidecar_is_reported(tmp_path):
    save_scene(tmp_path, _model(10), feature_arrays(_features(11)), {})
    with pytest.raises(GautoaoError, match="different runs"):
        load_scene(tmp_path)


def test_a_scene_is_rendered_the_way_it_was_fitted(registry):
    """Queries render a scene with the rasteriser recorded in its meta.json, whatever the config's
    splatter options say; scenes from before the record were all fitted classic with 0.3 px^2."""
    import torch

    from gautoao_core.components import SplatterRef
    from gautoao_core.reconstruct.meta import SceneMeta

    ref = SplatterRef(plugin="cpu", threads=1)  # the config: the splatter's defaults
    fitted_classic = {"rasterizer": {"rasterize_mode": "classic", "eps2d": 0.3}}
    for meta, mode, eps in ((fitted_classic, "classic", 0.3), ({}, "classic", 0.3),
                            ({"rasterizer": {"rasterize_mode": "antialiased", "eps2d": 0.1}}, "antialiased", 0.1)):
        o = splatter_for_scene(ref, registry, SceneMeta.model_validate(meta)).options
        assert (o.rasterize_mode, o.eps2d, o.threads) == (mode, eps, 1)
    # and the two modes do render one model differently (small Gaussians, 8 px from the camera)
    args = (torch.tensor([[0.0, 0.0, 1.0], [0.01, 0.0, 1.0]]), torch.tensor([[1.0, 0, 0, 0]] * 2),
            torch.full((2, 3), 1e-3), torch.full((2,), 0.9), torch.ones(2, 1), torch.eye(4)[None],
            torch.tensor([[[300.0, 0, 16], [0, 300.0, 16], [0, 0, 1]]]), 32, 32)
    a = splatter_for_scene(ref, registry, SceneMeta.model_validate({"rasterizer": {"rasterize_mode": "antialiased",
                                                                                    "eps2d": 0.1}}))
    c = splatter_for_scene(ref, registry, SceneMeta.model_validate(fitted_classic))
    assert float(c.rasterize(*args).alphas.sum()) > 1.5 * float(a.rasterize(*args).alphas.sum())
