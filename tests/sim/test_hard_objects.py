"""The hard cases of the simulated library hold what their class says (plugins/sim/README.md)."""

from __future__ import annotations

import numpy as np
import pytest
from gautoao_plugins.sim.objects import CLASSES, OBJECT_NAMES, SimObject, build_object
from sim_helpers import make_devices

#: A pixel's footprint on the object at 320x240 (fx = 307.5 px) at the nearest and farthest object
#: depths of the demo trajectory (0.28 and 0.43 m: test_object_depths_of_the_trajectory).
NEAR_M, FAR_M = 0.28, 0.43
PIXEL_NEAR, PIXEL_FAR = NEAR_M / 307.5, FAR_M / 307.5


def _asked_parts(obj: SimObject) -> set[str]:
    return {t["part"] for t in obj.tasks}


def _cross_section(obj: SimObject, part: str) -> np.ndarray:
    """Extents (m) of the part's vertices along their principal axes, descending."""
    m = obj.mesh.select({obj.label_of(part)})
    v = m.vertices[np.unique(m.triangles)]
    d = v - v.mean(0)
    _, vecs = np.linalg.eigh(d.T @ d)
    return np.sort(np.ptp(d @ vecs, axis=0))[::-1]


def test_every_class_has_at_least_two_objects():
    counts = {c: sum(build_object(n).klass == c for n in OBJECT_NAMES) for c in CLASSES}
    assert all(v >= 2 for v in counts.values()), counts
    with pytest.raises(ValueError, match="not one of"):
        SimObject("x", "x", ["a"], {}, [], build_object("mug").mesh, [], 0.01, klass="hard")


@pytest.mark.parametrize("name", [n for n in OBJECT_NAMES if build_object(n).klass == "touching"])
def test_touching_objects_are_held_by_a_part_a_task_asks_for(name):
    obj = build_object(name)
    # the grasp point (origin of O) lies inside the bounding box of an asked-for part, across the fingers
    held = []
    for part in _asked_parts(obj):
        lo, hi = obj.mesh.select({obj.label_of(part)}).bounds()
        if (lo <= 0).all() and (hi >= 0).all() and hi[0] - lo[0] == pytest.approx(obj.grasp_width, rel=0.05):
            held.append(part)
    assert held, f"{name}: the fingers hold none of the parts its tasks ask for"


@pytest.mark.parametrize("name", [n for n in OBJECT_NAMES if build_object(n).klass == "thin"])
def test_thin_objects_are_one_colour_with_a_band_of_a_few_pixels(name):
    obj = build_object(name)
    assert len(set(obj.mesh.material.tolist())) == 1  # every part shares one material
    widths = [_cross_section(obj, p)[-1] for p in _asked_parts(obj)]
    # a band a few pixels wide from every distance (not sub-pixel: that is 'tiny')
    assert min(widths) >= PIXEL_FAR and min(widths) <= 4 * PIXEL_NEAR


@pytest.mark.parametrize("name", [n for n in OBJECT_NAMES if build_object(n).klass == "tiny"])
def test_tiny_objects_have_an_asked_part_thinner_than_two_pixels(name):
    obj = build_object(name)
    thinnest = min(_cross_section(obj, p)[1] for p in _asked_parts(obj))  # across a needle: its second extent
    assert thinnest < 2 * PIXEL_NEAR  # even from the nearest view


def test_object_depths_of_the_trajectory(sim_registry):
    for name in ("padlock", "pen", "probe"):
        cam, arm = make_devices(sim_registry, camera={"object": name, "world": name, "width": 320, "height": 240})
        depths = []
        with cam, arm:
            for tilt in (0.0, 25.0):  # the demo trajectory's two tilts of wrist 2
                arm.move_joints(np.radians([0.0, -70.0, -145.0, 35.0, 90.0 + tilt, 60.0]))
                f = cam.read()
                depths.append(f.depth[(f.labels >= 10) & (f.depth > 0)])
        z = np.concatenate(depths)
        assert NEAR_M < np.quantile(z, 0.02) and np.quantile(z, 0.98) < FAR_M, (name, z.min(), z.max())
