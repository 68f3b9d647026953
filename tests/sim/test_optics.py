"""The sim camera's optics: textures averaged over the pixel footprint, edges averaged over the pixel area."""

from __future__ import annotations

import numpy as np
import pytest
from sim_helpers import make_devices

from gautoao_core.errors import GautoaoError


def test_filtered_noise_is_the_average_of_point_samples_over_the_footprint():
    from gautoao_plugins.sim.render import solid_noise

    rng = np.random.default_rng(0)
    p = rng.uniform(-3, 3, (64, 3)).astype(np.float32)
    sigma = rng.uniform(0.02, 0.4, 64).astype(np.float32)
    # Monte Carlo: the mean of point samples spread by an isotropic Gaussian of std sigma.
    samples = np.stack([solid_noise(p + sigma[:, None] * rng.normal(size=p.shape).astype(np.float32))
                        for _ in range(4000)])
    mc, se = samples.mean(0), samples.std(0) / np.sqrt(len(samples))
    exact = solid_noise(p, sigma)
    z = np.abs(mc - exact) / se  # within the Monte Carlo error (64 points: 5 standard errors)
    assert z.max() < 5.0 and np.abs(mc - exact).mean() < 0.01, (z.max(), np.abs(mc - exact).mean())
    # ... and the filter does something: wide footprints are far from the point sample.
    assert np.abs(exact - solid_noise(p))[sigma > 0.25].mean() > 0.1


def test_texture_finer_than_the_footprint_fades_to_its_mean_colour():
    from gautoao_plugins.sim.mesh import Material
    from gautoao_plugins.sim.render import MaterialTable

    mats = MaterialTable.from_materials([Material((0.3, 0.2, 0.1), (0.1, 0.05, 0.0), "speckle", 400.0)])
    rng = np.random.default_rng(1)
    p = rng.uniform(0, 0.05, (4000, 3)).astype(np.float32)
    ids = np.zeros(len(p), np.int64)
    sharp = mats.albedo(ids, p)
    fine = mats.albedo(ids, p, np.full(len(p), 0.004, np.float32))  # a 4 mm footprint: 1.6 cycles of the base
    assert sharp[:, 0].std() > 0.05 and fine[:, 0].std() < 0.2 * sharp[:, 0].std()
    # What remains is the pattern's mean colour, between its two colours.
    assert 0.1 < fine[:, 0].mean() < 0.3


def _frame(reg, **camera):
    cam, arm = make_devices(reg, camera={"noise_strength": 0.0, **camera}, arm={"noise_strength": 0.0})
    with cam, arm:
        arm.move_joints(np.radians([0.0, -70.0, -145.0, 35.0, 110.0, 100.0]))
        return cam.read()


def test_supersampling_blends_edges_and_keeps_depth_and_labels_of_the_centre_ray(sim_registry):
    one = _frame(sim_registry, supersample=1)
    three = _frame(sim_registry, supersample=3)
    # The centre ray of a 3 x 3 pixel is the single ray of supersample 1.
    same = one.labels == three.labels
    assert same.mean() > 0.999
    both = same & (one.depth > 0) & (three.depth > 0)
    assert np.allclose(one.depth[both], three.depth[both], atol=1e-3)
    # Colour: inside a surface both agree; at the object's silhouette the supersampled pixel mixes
    # object and background, so it differs from either single sample.
    import cv2

    obj = (one.labels > 0).astype(np.uint8)
    ker = np.ones((3, 3), np.uint8)
    edge = (cv2.dilate(obj, ker) > 0) & ~(cv2.erode(obj, ker) > 0)
    inner = cv2.erode(obj, np.ones((5, 5), np.uint8)) > 0
    d = np.abs(one.rgb.astype(np.float32) - three.rgb.astype(np.float32)).mean(-1)
    assert edge.sum() > 100 and inner.sum() > 100
    assert d[edge].mean() > 3 * d[inner].mean(), (d[edge].mean(), d[inner].mean())


def test_even_supersampling_is_refused_with_the_reason(sim_registry):
    from gautoao_core.config import load_config, resolve

    cfg = load_config(data={"capture": {"camera": {"plugin": "sim", "supersample": 2}, "arm": {"plugin": "sim"}}})
    with pytest.raises(GautoaoError, match=r"capture\.camera\.supersample: .*must be odd"):
        resolve(cfg, sim_registry, stages=["capture"])
