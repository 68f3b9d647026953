"""report.html: the fit's loss and PSNR curves from scene/fit_history.json and the heat maps' colour bar."""

from __future__ import annotations

import re

import numpy as np

from gautoao_core.capture import encode_png
from gautoao_core.query.answer import heat_colours
from gautoao_core.query.report import write_report
from gautoao_core.query.result import AnswerSource, Counts, ResultRecord
from gautoao_core.reconstruct.scene import save_fit_history


def _history() -> list[dict]:
    steps = np.arange(10, 310, 10)
    loss = 0.02 + 0.3 * np.exp(-steps / 60)
    psnr = 32 - 14 * np.exp(-steps / 80)
    pts = [{"step": int(s), "loss": round(float(lo), 5), "psnr": round(float(p), 3), "n": 900}
           for s, lo, p in zip(steps, loss, psnr, strict=True)]
    pts[4]["psnr"] = float("nan")  # a step whose PSNR was not computed stays off the PSNR curve
    return pts


def _result(d):
    d.mkdir(parents=True)
    (d / "heatmap_0.png").write_bytes(encode_png(np.zeros((8, 8, 3), np.uint8)))
    T = np.eye(4).tolist()
    return ResultRecord(object="a mug", task="pour water", part="handle", part_source="config", part_raw="handle",
                        mode="gautoao", level="subpart", confidence=0.8, heatmaps=["heatmap_0.png"],
                        extents_m=[0.01, 0.02, 0.03], T_E_O=T, T_W_O=T,
                        counts=Counts(gaussians=900, object=300, part=40),
                        timings_s={"select_s": 0.001, "query_s": 0.02, "pose_s": 0.001}, query_info={}, pose={},
                        source=AnswerSource(path=None, frames=3), versions={"gautoao": "0"})


def _polyline(page: str, series: str) -> tuple[np.ndarray, np.ndarray]:
    """The plotted (step, value) pairs of a curve, read back through its axis ranges and viewBox."""
    svg = next(s for s in re.findall(r"<svg class=\"fit-curve\".*?</svg>", page) if f'data-series="{series}"' in s)
    rect = re.search(r'<rect x="(\d+)" y="(\d+)" width="(\d+)" height="(\d+)"', svg)
    left, top, w, h = (float(v) for v in rect.groups())
    line = re.search(r'data-x="(\S+) (\S+)" data-y="(\S+) (\S+)" stroke="[^"]+" points="([^"]+)"', svg)
    x0, x1, y0, y1 = (float(v) for v in line.groups()[:4])
    px, py = np.array([[float(a) for a in pt.split(",")] for pt in line.group(5).split()]).T
    return x0 + (px - left) / w * (x1 - x0), y1 - (py - top) / h * (y1 - y0)


def test_report_has_the_fit_curves_and_the_colour_bar(tmp_path):
    run = tmp_path / "run"
    hist = _history()
    save_fit_history(run / "scene", hist, [])
    path = write_report(run, [_result(run / "results" / "pour-water")], [run / "results" / "pour-water"],
                        capture_views=[])
    page = path.read_text()
    assert "<script" not in page and "http" not in page  # self-contained: nothing to fetch
    steps, loss = _polyline(page, "loss")
    np.testing.assert_allclose(steps, [h["step"] for h in hist], atol=0.01)
    np.testing.assert_allclose(loss, [h["loss"] for h in hist], atol=0.01 * 0.4 / 118)
    steps, psnr = _polyline(page, "psnr")
    good = [h for h in hist if np.isfinite(h["psnr"])]
    assert len(good) == len(hist) - 1
    np.testing.assert_allclose(steps, [h["step"] for h in good], atol=0.01)
    np.testing.assert_allclose(psnr, [h["psnr"] for h in good], atol=1e-3)
    # the colour bar is the heat maps' own colour map, low to high
    stops = re.findall(r'<stop offset="([\d.]+)" stop-color="#([0-9a-f]{6})"/>', page)
    offsets = np.array([float(o) for o, _ in stops])
    rgb = np.array([[int(c[i:i + 2], 16) for i in (0, 2, 4)] for _, c in stops])
    assert offsets[0] == 0 and offsets[-1] == 1 and len(stops) >= 5
    np.testing.assert_array_equal(rgb, heat_colours(offsets))
    assert 'fill="url(#turbo)"' in page


def test_report_without_history_has_no_curves(tmp_path):
    run = tmp_path / "run"
    path = write_report(run, [_result(run / "results" / "t")], [run / "results" / "t"], capture_views=[])
    page = path.read_text()
    assert "fit-curve" not in page and "colour-bar" in page
