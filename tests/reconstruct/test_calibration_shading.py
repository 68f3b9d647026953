"""Pixel convention at the splatter boundary, the learned extrinsic correction, Blinn-Phong shading."""

from __future__ import annotations

import numpy as np
import pytest


def _psnr(a, b, m):
    return 10 * np.log10(1.0 / max(float(((a - b) ** 2)[m].mean()), 1e-12))


def test_raster_K_puts_capture_pixels_on_pixel_centres(splatter):
    """Points back-projected from a capture's depth (OpenCV pixel centres) re-render onto their own
    pixels only with the principal point shifted half a pixel for the rasteriser."""
    import torch

    from gautoao_core.geometry import backproject, raster_K
    from gautoao_core.reconstruct.synthetic import _arm_pose, _camera_pose, render_view
    from gautoao_core.types import Intrinsics

    W, H = 64, 48
    intr = Intrinsics(W, H, 80.0, 80.0, (W - 1) / 2, (H - 1) / 2)
    T_E_C = np.linalg.inv(_arm_pose(0.3, 0.1)) @ _camera_pose()
    rgb, depth, part = render_view(T_E_C, intr)
    m = part >= 0
    pts, _ = backproject(depth, intr.K, m)
    n = len(pts)
    quats = torch.zeros(n, 4)
    quats[:, 0] = 1
    scales = torch.from_numpy((pts[:, 2:3] / intr.fx * 0.4).repeat(3, 1).astype(np.float32))
    got = {}
    for name, K in (("capture K", intr.K), ("raster_K", raster_K(intr.K))):
        out = splatter.rasterize(torch.from_numpy(pts.astype(np.float32)), quats, scales, torch.full((n,), 0.99),
                                 torch.from_numpy(rgb[m].astype(np.float32)), torch.eye(4)[None],
                                 torch.from_numpy(K.astype(np.float32))[None], W, H)
        got[name] = _psnr(out.colors[0].numpy(), rgb, m)
    assert got["raster_K"] > got["capture K"] + 1.0, got


def test_intrinsics_scaled_keeps_pixel_centres():
    from gautoao_core.types import Intrinsics

    # pixel centres at integer coordinates: the centre of the image stays the centre
    i = Intrinsics(640, 480, 600.0, 600.0, 319.5, 239.5).scaled(320, 240)
    assert (i.cx, i.cy) == (159.5, 119.5)


@pytest.fixture(scope="module")
def miscalibrated(tmp_path_factory):
    from gautoao_core.geometry import make_T, rotvec_to_matrix
    from gautoao_core.reconstruct.synthetic import write_synthetic_capture

    err = make_T(rotvec_to_matrix(np.radians([0.0, 2.5, 1.0])), [0.004, -0.002, 0.0])
    root = write_synthetic_capture(tmp_path_factory.mktemp("miscal") / "capture", 12, 64, 48, T_W_C_error=err)
    return root, err


HELD = [1, 5, 9]


def _fit_and_score(root, optimise: bool, splatter, **fit):
    """Fit on all frames but HELD, render HELD from their (corrected) recorded poses: masked PSNR."""
    from gautoao_core.capture import read_capture
    from gautoao_core.config import load_config
    from gautoao_core.reconstruct.data import load_views
    from gautoao_core.reconstruct.losses import masked_psnr
    from gautoao_core.reconstruct.stage import fit_views
    from gautoao_core.reconstruct.views import render

    cap = read_capture(root)
    views = load_views(cap, [i for i in range(len(cap)) if i not in HELD])
    held = load_views(cap, HELD)
    rc = load_config(data={"reconstruct": {"iterations": 300, "poses": {"extrinsic": {"optimise": optimise,
                                                                                      "from_step": 50, "lr": 3e-3}},
                                           "fit": {"checkpoint_every": 1000, **fit}}}).reconstruct
    fit, _ = fit_views(views, rc, splatter, T_W_C=cap.T_W_C)
    T = held.T_E_C if fit.camera_correction is None else held.T_E_C @ fit.camera_correction
    pred = render(splatter, fit.model, T, held.intrinsics.K, held.width, held.height, shading=fit.shading,
                  R_W_C=cap.T_W_C[:3, :3]).colors.numpy()
    return fit, masked_psnr(pred, held.rgb, held.mask)


def test_extrinsic_correction_undoes_a_calibration_error(miscalibrated, splatter):
    """A 2.7 deg / 4.5 mm T_W_C error: with the shared correction the held-out frames, rendered
    from their recorded poses, match far better (the correction is a calibration, not per frame)."""
    root, err = miscalibrated
    off, psnr_off = _fit_and_score(root, False, splatter)
    on, psnr_on = _fit_and_score(root, True, splatter)
    assert off.camera_correction is None and on.camera_correction is not None
    # Measured gain on the defaults: 0.90 dB (antialiased rasteriser, optim.lr_scales 4e-2).
    assert psnr_on > psnr_off + 0.6, (psnr_off, psnr_on)
    # The correction follows the silhouettes, which the alpha loss holds outside the mask. The
    # default one-pixel background clearance makes the background known on most of the band
    # around the mask, where that loss is lifted, so the correction gains less here than with a
    # 4 px clearance (measured 1.40 dB, bar 1.0 dB): the mechanism itself must keep its larger
    # effect where the alpha loss holds.
    _, psnr_off4 = _fit_and_score(root, False, splatter, background={"clearance_px": 4})
    _, psnr_on4 = _fit_and_score(root, True, splatter, background={"clearance_px": 4})
    assert psnr_on4 > psnr_off4 + 1.0, (psnr_off4, psnr_on4)
    assert psnr_on4 - psnr_off4 > psnr_on - psnr_off, (psnr_off, psnr_on, psnr_off4, psnr_on4)


def test_phong_highlight_where_the_normal_bisects_light_and_view():
    import torch

    from gautoao_core.reconstruct.appearance import rgb_of
    from gautoao_core.reconstruct.gaussians import SPECULAR_INIT

    L = np.array([0.0, 0.0, 1.0])
    cam = torch.tensor([0.0, 0.0, 1.0])  # camera on +z, looking at the origin: view direction +z too
    normals = torch.tensor([[0.0, 0.0, 1.0], [1.0, 0.0, 0.2]])  # facing the half vector / nearly side-on
    params = {"means": torch.zeros(2, 3), "sh0": torch.zeros(2, 3), "normals": normals,
              "specular": torch.tensor([[2.0, np.log(30.0)], list(SPECULAR_INIT)], dtype=torch.float32)}
    shading = {"light_W": torch.tensor(L, dtype=torch.float32), "ambient": torch.tensor(0.3),
               "diffuse": torch.tensor(0.7)}
    lam = rgb_of(params, cam, {**shading, "model": "lambert"}, torch.eye(3))
    pho = rgb_of(params, cam, {**shading, "model": "phong"}, torch.eye(3))
    hl = (pho - lam)[:, 0]
    assert float(hl[0]) == pytest.approx(1 / (1 + np.exp(-2.0)), rel=1e-4)  # n . h = 1: the full strength
    assert float(hl[1]) < 1e-3


def test_specular_parameters_survive_the_scene_files(tmp_path):
    from gautoao_core.reconstruct.gaussians import GaussianModel
    from gautoao_core.reconstruct.scene import load_scene, save_scene

    rng = np.random.default_rng(0)
    n = 5
    q = rng.normal(size=(n, 4)).astype(np.float32)
    m = GaussianModel(rng.normal(size=(n, 3)).astype(np.float32), q, rng.normal(size=(n, 3)).astype(np.float32),
                      rng.normal(size=n).astype(np.float32), rng.normal(size=(n, 3)).astype(np.float32),
                      specular=rng.normal(size=(n, 2)).astype(np.float32))
    save_scene(tmp_path, m, None, {})
    back = load_scene(tmp_path).model
    np.testing.assert_array_equal(back.specular, m.specular)


@pytest.fixture(scope="module")
def glossy(tmp_path_factory):
    """Spheres under a light fixed in W with one white highlight (strength 0.5, shininess 30): each
    surface point catches it in a few of the 16 views only."""
    from gautoao_core.reconstruct.synthetic import write_synthetic_capture

    return write_synthetic_capture(tmp_path_factory.mktemp("glossy") / "capture", 16, 128, 96, highlight=(0.5, 30.0))


def _glossy_fit(root, splatter, smoothness: float):
    """Fit on all frames but every 4th; (held-out PSNR over the static background, fitted model)."""
    from gautoao_core.capture import read_capture
    from gautoao_core.config import load_config
    from gautoao_core.reconstruct.data import load_views
    from gautoao_core.reconstruct.losses import masked_psnr
    from gautoao_core.reconstruct.stage import fit_views
    from gautoao_core.reconstruct.views import render

    cap = read_capture(root)
    held_idx = list(range(1, len(cap), 4))
    views = load_views(cap, [i for i in range(len(cap)) if i not in held_idx])
    held = load_views(cap, held_idx)
    rc = load_config(data={"reconstruct": {"iterations": 300, "fit": {
        "checkpoint_every": 10 ** 6, "shading": {"specular_smoothness": smoothness}}}}).reconstruct
    fit, _ = fit_views(views, rc, splatter, T_W_C=cap.T_W_C)
    T = held.T_E_C @ fit.camera_correction
    out = render(splatter, fit.model, T, held.intrinsics.K, held.width, held.height, shading=fit.shading,
                 R_W_C=cap.T_W_C[:3, :3])
    pred = fit.background.composite(out.colors.numpy(), out.alphas.numpy())
    return masked_psnr(pred, held.rgb, held.mask), fit.model


def test_shared_highlight_prior_generalises_to_held_out_views(glossy, splatter):
    """Fitted per Gaussian, the highlight strengths and shininesses scatter, since each Gaussian sees
    its highlight in few views; the neighbour prior (the default) makes one surface share them, and the
    held-out views, whose highlights fall between the training views', match better (measured: +0.67 dB,
    shininess 10-90 % range 5-53 without, 12-33 with)."""
    psnr_off, off = _glossy_fit(glossy, splatter, 0.0)
    psnr_on, on = _glossy_fit(glossy, splatter, 0.1)
    assert psnr_on > psnr_off + 0.3, (psnr_off, psnr_on)

    def spread(model):
        lo, hi = np.percentile(model.specular[:, 1], [10, 90])  # log shininess
        return hi - lo

    assert spread(on) < 0.7 * spread(off), (spread(off), spread(on))


def test_specular_prior_gradient_matches_autograd_and_follows_the_model(tiny_capture, splatter):
    """The prior's hand-made gradient (a sparse graph Laplacian) equals autograd's of the loss it
    documents, the value is zero for a shared highlight, and the neighbourhoods follow the model."""
    import torch

    from gautoao_core.capture import read_capture
    from gautoao_core.config import load_config
    from gautoao_core.reconstruct.data import load_views
    from gautoao_core.reconstruct.gaussians import GaussianModel
    from gautoao_core.reconstruct.init import fused_cloud
    from gautoao_core.reconstruct.trainer import Fitter

    cap = read_capture(tiny_capture)
    views = load_views(cap, list(range(len(cap))))
    rc = load_config(data={"reconstruct": {"fit": {"shading": {"specular_neighbours": 4}}}}).reconstruct
    cloud = fused_cloud(views, max_points=rc.fit.init_max_points)
    fitter = Fitter(views, splatter, rc, GaussianModel.from_cloud(cloud, sh_degree=1), cloud.extent, R_W_C=cap.T_W_C)
    n = fitter.params["means"].shape[0]
    value, grad = fitter._specular_prior()
    assert value == 0.0 and not grad.any()  # every Gaussian starts with the same highlight
    assert fitter._neighbours.shape == (n, 4)
    with torch.no_grad():
        fitter.params["specular"].add_(torch.randn(n, 2, generator=torch.Generator().manual_seed(0)))
    value, grad = fitter._specular_prior()
    sp = fitter.params["specular"].detach().double().requires_grad_(True)
    nb = torch.from_numpy(fitter._neighbours)
    ref = ((sp[:, None, :] - sp[nb]) ** 2).mean()  # the documented loss, through autograd
    ref.backward()
    assert value == pytest.approx(float(ref.detach()), rel=1e-9)
    np.testing.assert_allclose(grad, sp.grad.numpy(), rtol=1e-9, atol=1e-15)
    fitter.params = {k: torch.nn.Parameter(v.detach()[: n // 2]) for k, v in fitter.params.items()}
    fitter._specular_prior()
    assert fitter._neighbours.shape == (n // 2, 4)  # recomputed when the model shrinks
