"""`gautoao view` in a real browser: Debian's headless Chromium renders the viser page (software
WebGL) and is driven over the DevTools protocol. The object must be drawn where it projects; a task
typed into the page's task box and submitted with a click on its "answer" button must move the
highlight.

A browser that cannot start fails this test (it is not skipped): install Debian's `chromium`.
"""

import socket
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from cdp_browser import Browser

pytestmark = pytest.mark.slow

W, H = 800, 600
TASK_BOX = "[...document.querySelectorAll('input')].find(e => e.value === 'enjoy it')"
ANSWER_BUTTON = "[...document.querySelectorAll('button')].find(e => e.textContent.trim() === 'answer')"


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _wait(cond: Callable[[], object], timeout: float, what: str) -> None:
    deadline = time.monotonic() + timeout
    while not cond():
        assert time.monotonic() < deadline, what
        time.sleep(0.5)


def _read(path: Path) -> np.ndarray:
    import cv2

    img = cv2.imread(str(path), cv2.IMREAD_COLOR)
    assert img is not None and img.shape == (H, W, 3), f"bad screenshot {path}"
    return img[..., ::-1].astype(np.int32)  # RGB


def _screenshot_until(browser: Browser, path: Path, done: Callable[[np.ndarray], bool], timeout: float) -> np.ndarray:
    """Screenshots every few seconds until ``done(image)`` (software WebGL takes a while); the last one."""
    deadline = time.monotonic() + timeout
    while True:
        img = _read(browser.screenshot(path))
        if done(img) or time.monotonic() > deadline:
            return img
        time.sleep(3.0)


def _project(viewer, points: np.ndarray) -> np.ndarray:
    """(N, 2) pixel coordinates of E-frame points in the browser's starting view."""
    from gautoao_core.viewer import FOV_DEG

    eye, target = viewer.camera_eye, viewer.camera_target
    f = (target - eye) / np.linalg.norm(target - eye)
    r = np.cross(f, [0.0, 0.0, 1.0])
    r /= np.linalg.norm(r)
    u = np.cross(r, f)
    d = points - eye
    z = d @ f
    focal = (H / 2) / np.tan(np.radians(FOV_DEG) / 2)
    return np.stack([W / 2 + focal * (d @ r) / z, H / 2 - focal * (d @ u) / z], axis=1)


def _footprint(px: np.ndarray, radius: int) -> np.ndarray:
    """(H, W) bool: pixels within ``radius`` of any projected point (drawn as squares)."""
    m = np.zeros((H, W), bool)
    for x, y in np.round(px).astype(int):
        if 0 <= x < W and 0 <= y < H:
            m[max(y - radius, 0):y + radius + 1, max(x - radius, 0):x + radius + 1] = True
    return m


def _ui_free() -> np.ndarray:
    """Pixels not under the GUI panel (top right), the WebGL notice (top left) or the axes widget."""
    m = np.ones((H, W), bool)
    m[:320, 455:] = False
    m[:160, :320] = False
    m[530:, :70] = False
    return m


def _red(img: np.ndarray) -> np.ndarray:
    return (img[..., 0] > 170) & (img[..., 1] < 110) & (img[..., 2] < 110)


def _iou(a: np.ndarray, b: np.ndarray) -> float:
    return float((a & b).sum() / max((a | b).sum(), 1))


def test_viewer_in_chromium_draws_the_object_and_a_typed_task_moves_the_highlight(built_run, tmp_path):
    from gautoao_core import Scene
    from gautoao_core.viewer import open_viewer

    scene = Scene.load(built_run)
    viewer = open_viewer(scene, port=_free_port())
    browser = None
    try:
        browser = Browser(tmp_path / "profile", W, H)
        assert viewer.url.startswith("http://127.0.0.1:")  # loopback by default
        first = viewer.current
        assert first is not None and first.part == "blossoms" and first.task == "enjoy it"
        g = scene.gaussians
        px = _project(viewer, g.means[g.opacities > 0.5])
        ok = _ui_free()
        inside = _footprint(px, 2) & ok
        outside = ~_footprint(px, 40) & ok
        assert inside.sum() > 500

        def drawn(img):
            return np.abs(img - 255).sum(-1) > 40  # viser's background is white

        part1 = _footprint(_project(viewer, g.means[first.indices]), 3)

        def on_part(img, own, other):
            # red pixels, more of them on ``own``'s footprint than on ``other``'s: a screenshot taken
            # while the page is still fading in or reconnecting has red elsewhere (the connection banner)
            red = _red(img) & ok
            return red.sum() > 100 and own[red].mean() > other[red].mean()

        browser.navigate(viewer.url)
        _wait(lambda: viewer.server.get_clients(), 180, "the page did not connect to the viewer")
        # the page fades in: wait until the object is drawn and its highlight is at full colour
        shot1 = _screenshot_until(browser, tmp_path / "first.png",
                                  lambda im: drawn(im)[inside].mean() > 0.6 and on_part(im, part1, ~part1), 180)
        assert drawn(shot1)[inside].mean() > 0.6, "the splats are not where the object projects"
        assert drawn(shot1)[outside].mean() < 0.1
        red1 = _red(shot1) & ok
        assert red1.sum() > 100, "the selected part is not highlighted"

        # type a new task into the page's task box and click "answer", as a person would
        browser.type_into(TASK_BOX, "put it into the vase")
        _wait(lambda: viewer.task_box.value == "put it into the vase", 60, "the typed task did not reach the viewer")
        button = browser.centre_of(ANSWER_BUTTON)
        assert button is not None
        browser.click(*button)
        _wait(lambda: len(viewer.answers) == 2, 180, "the click did not answer the task")
        second = viewer.current
        assert second.part == "stems" and "#2 *put it into the vase* -> **stems**" in viewer.history.content
        part2 = _footprint(_project(viewer, g.means[second.indices]), 3)
        shot2 = _screenshot_until(browser, tmp_path / "second.png",
                                  lambda im: _iou(_red(im) & ok, red1) < 0.5 and on_part(im, part2, part1), 180)
        clients = len(viewer.server.get_clients())
    finally:
        if browser is not None:
            browser.close()
        viewer.close()

    red2 = _red(shot2) & ok
    assert clients == 1, f"the page lost its connection ({clients} clients); see {tmp_path / 'second.png'}"
    assert red2.sum() > 100 and _iou(red1, red2) < 0.5, "the highlight did not move"
    # each shot's red pixels lie on its own answer's part more than on the other's
    for red, own, other, name in ((red1, part1, part2, "first"), (red2, part2, part1, "second")):
        assert own[red].mean() > other[red].mean(), (
            f"{name} shot: {own[red].mean():.2f} of the red pixels on its part, {other[red].mean():.2f} on the other's; "
            f"see {tmp_path / (name + '.png')}")


def test_toggles_change_the_colours(built_run):
    from gautoao_core import Scene
    from gautoao_core.viewer import HIGHLIGHT, Viewer

    scene = Scene.load(built_run)
    viewer = Viewer(scene, port=_free_port())
    try:
        base = viewer.colours()
        ans = viewer.submit(None, "enjoy it")
        hi = viewer.colours()
        assert np.allclose(hi[ans.indices], 0.25 * base[ans.indices] + 0.75 * HIGHLIGHT)
        rest = np.setdiff1d(np.arange(len(scene)), ans.indices)
        assert np.allclose(hi[rest], base[rest])
        viewer.set_toggles(highlight=False, relevancy=True)
        heat = viewer.colours()  # TURBO: the most relevant Gaussians are red-brown, the least blue
        top, low = np.argmax(ans.relevancy), np.argmin(ans.relevancy[ans.object_indices])
        assert heat[top][0] > heat[top][2] and heat[ans.object_indices[low]][2] > heat[ans.object_indices[low]][0]
        viewer.set_toggles(relevancy=False)
        assert np.allclose(viewer.colours(), base)
    finally:
        viewer.close()


def test_missing_viser_names_the_extra(monkeypatch, built_run):
    import builtins

    from gautoao_core.errors import MissingDependencyError
    from gautoao_core.viewer import _import_viser

    real = builtins.__import__

    def no_viser(name, *args, **kwargs):
        if name == "viser":
            raise ImportError("No module named 'viser'")
        return real(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_viser)
    with pytest.raises(MissingDependencyError, match=r"gautoao\[viewer\]"):
        _import_viser()
