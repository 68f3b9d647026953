"""report.html: one self-contained page (images inlined, no scripts, nothing fetched) with views, the
fit's loss and PSNR curves (inline SVG from scene/fit_history.json), per task the calibrated
confidence with its evidence (and, when it is low, the suggested views), heat maps with their
colour bar, part, pose, numbers."""

from __future__ import annotations

import base64
import html
from pathlib import Path
from typing import Any

import numpy as np

from ..capture import atomic_write_bytes
from .result import ResultRecord

_CSS = """
body{font-family:system-ui,-apple-system,Segoe UI,Roboto,sans-serif;margin:2rem auto;max-width:1100px;color:#222}
h1{font-size:1.6rem;margin-bottom:.2rem} h2{font-size:1.25rem;margin-top:2.2rem;border-bottom:1px solid #ddd}
.sub{color:#666;margin-top:0} .part{font-size:1.5rem;font-weight:600;color:#c0392b}
.row{display:flex;flex-wrap:wrap;gap:.6rem} .row figure{margin:0} .row img{height:200px;border-radius:4px}
figcaption{font-size:.8rem;color:#666;text-align:center}
table{border-collapse:collapse;font-size:.9rem} td,th{padding:.25rem .6rem;border-bottom:1px solid #eee;text-align:left}
.mat td{font-family:ui-monospace,Menlo,monospace;text-align:right} .kv th{color:#555;font-weight:500}
.card{display:grid;grid-template-columns:1fr 1fr;gap:1.5rem}
svg text{font-size:11px;fill:#555} .curve{fill:none;stroke-width:1.6}
"""
#: Size of a curve panel and its margins (left, right, top, bottom), in SVG pixels.
_W, _H, _ML, _MR, _MT, _MB = 440, 170, 58, 12, 22, 30
_BAR_STOPS = 11


def curve_svg(points: list[dict[str, Any]], key: str, label: str, colour: str) -> str:
    """One inline SVG line chart of ``points[i][key]`` over ``points[i]["step"]`` (non-finite values
    left out). The polyline carries its axis ranges (``data-x``, ``data-y``: "lo hi") so the plotted
    values can be read back from its coordinates."""
    xy = [(float(p["step"]), float(p[key])) for p in points if isinstance(p.get(key), (int, float))
          and np.isfinite(p[key])]
    if not xy:
        return ""
    x, y = np.array(xy).T
    x0, x1 = float(x.min()), float(max(x.max(), x.min() + 1))
    y0, y1 = float(y.min()), float(y.max())
    pad = (y1 - y0) * 0.05 or max(abs(y0) * 0.05, 1e-6)
    y0, y1 = y0 - pad, y1 + pad
    pw, ph = _W - _ML - _MR, _H - _MT - _MB
    px = _ML + (x - x0) / (x1 - x0) * pw
    py = _MT + (y1 - y) / (y1 - y0) * ph
    pts = " ".join(f"{a:.2f},{b:.2f}" for a, b in zip(px, py, strict=True))
    bottom, right = _MT + ph, _ML + pw
    return (f'<svg class="fit-curve" width="{_W}" height="{_H}" viewBox="0 0 {_W} {_H}" role="img" '
            f'aria-label="{html.escape(label)}"><title>{html.escape(label)}</title>'
            f'<rect x="{_ML}" y="{_MT}" width="{pw}" height="{ph}" fill="#fafafa" stroke="#ccc"/>'
            f'<text x="{_ML}" y="14">{html.escape(label)}</text>'
            f'<text x="{_ML - 4}" y="{_MT + 4}" text-anchor="end">{y1:.3g}</text>'
            f'<text x="{_ML - 4}" y="{bottom}" text-anchor="end">{y0:.3g}</text>'
            f'<text x="{_ML}" y="{bottom + 14}">{x0:.0f}</text>'
            f'<text x="{right}" y="{bottom + 14}" text-anchor="end">step {x1:.0f}</text>'
            f'<polyline class="curve" data-series="{key}" data-x="{x0!r} {x1!r}" data-y="{y0!r} {y1!r}" '
            f'stroke="{colour}" points="{pts}"/></svg>')


def fit_section(history: list[dict[str, Any]]) -> str:
    """The fit's loss and training-PSNR curves (empty when the scene has no history)."""
    charts = [curve_svg(history, "loss", "fit loss", "#c0392b"),
              curve_svg(history, "psnr", "training PSNR (batch view, object mask), dB", "#2471a3")]
    charts = [c for c in charts if c]
    if not charts:
        return ""
    return ("<h2>Reconstruction</h2><div class='row'>" + "".join(charts) + "</div>"
            f"<p class='sub'>{len(history)} points, every 10 fit steps, from <code>scene/fit_history.json</code>.</p>")


def colour_bar() -> str:
    """An inline SVG colour bar of the heat maps' colour map (TURBO), low to high relevancy."""
    from .answer import heat_colours

    v = np.linspace(0, 1, _BAR_STOPS)
    stops = "".join(f'<stop offset="{o:.2f}" stop-color="#{r:02x}{g:02x}{b:02x}"/>'
                    for o, (r, g, b) in zip(v, heat_colours(v), strict=True))
    return ('<figure><svg class="colour-bar" width="220" height="44" viewBox="0 0 220 44" role="img" '
            'aria-label="relevancy colour bar"><defs><linearGradient id="turbo">' + stops + "</linearGradient></defs>"
            '<rect x="10" y="4" width="200" height="16" fill="url(#turbo)" stroke="#999"/>'
            '<text x="10" y="34">0 (low)</text><text x="210" y="34" text-anchor="end">1 (high)</text></svg>'
            "<figcaption>part relevancy, min-max normalised over the object</figcaption></figure>")


def confidence_section(res: ResultRecord, result_dir: Path) -> str:
    """The answer's calibrated confidence with its evidence (query_info.confidence.features) and,
    when it is low, the suggested views of result.json's ``suggested_views`` (query/next_views.py)."""
    from .next_views import LOW_CONFIDENCE

    conf = float(res.confidence)
    info = res.query_info.get("confidence") or {}
    level = "low" if conf < LOW_CONFIDENCE else "ok"
    out = [f"<div class='confidence' data-confidence='{conf:.4f}' data-level='{level}'><h3>Confidence: {conf:.2f}</h3>"
           "<p class='sub'>The calibrated probability that the part is localised right (docs/evaluation.md, "
           "Confidence).</p>"]
    feats = info.get("features") or {}
    if feats:
        out.append("<table class='kv'>" + "".join(f"<tr><th>{html.escape(k)}</th><td>{float(v):+.3f}</td></tr>"
                                                 for k, v in feats.items()))
        if "selector_agreement" in info:
            out.append(f"<tr><th>selector agreement</th><td>{float(info['selector_agreement']):.2f}</td></tr>")
        out.append("</table>")
    sv = res.suggested_views or {}
    if sv.get("views"):
        out.append(f"<h3>Suggested views</h3><p class='sub'>The confidence is below {LOW_CONFIDENCE:.2f}: these arm "
                   f"poses would raise it to about {float(sv.get('predicted_confidence', 0)):.2f}. Add them with "
                   f"<code>gautoao capture CONFIG --out CAPTURE --resume --views "
                   f"{html.escape(str(result_dir / str(sv.get('file', 'views.json'))))}</code>.</p>"
                   "<table class='suggested-views'><tr><th>view</th><th>wrist change</th><th>from frame</th>"
                   "<th>joints (deg)</th><th>confidence after</th></tr>")
        for k, v in enumerate(sv["views"]):
            joints = " ".join(f"{a:.1f}" for a in np.degrees(np.asarray(v["joints"], float)))
            out.append(f"<tr><td>{k}</td><td>{float(v['wrist_change_deg']):+.0f}&deg;</td><td>{int(v['from_frame'])}</td>"
                       f"<td>{joints}</td><td>{float(v['confidence_after']):.2f}</td></tr>")
        out.append("</table>")
    elif sv.get("unavailable"):
        out.append(f"<p class='sub'>No suggested views: {html.escape(str(sv['unavailable']))}</p>")
    return "".join(out) + "</div>"


def _img(path: Path, alt: str) -> str:
    data = base64.b64encode(path.read_bytes()).decode()
    return f'<img alt="{html.escape(alt)}" src="data:image/png;base64,{data}">'


def _matrix(T: list[list[float]]) -> str:
    rows = "".join("<tr>" + "".join(f"<td>{v:+.4f}</td>" for v in r) + "</tr>" for r in T)
    return f'<table class="mat">{rows}</table>'


def write_report(run_dir: Path, results: list[ResultRecord], result_dirs: list[Path], *,
                 capture_views: list[Path], preprocess_summary: str = "", title: str = "GauTOAO result",
                 scene_dir: Path | None = None) -> Path:
    """Write ``run_dir/report.html``; the fit's curves come from ``scene_dir`` (default ``run_dir/scene``)."""
    from ..reconstruct.scene import load_fit_history

    history = load_fit_history(scene_dir if scene_dir is not None else run_dir / "scene")
    parts = [f"<!doctype html><html><head><meta charset='utf-8'><title>{html.escape(title)}</title>"
             f"<style>{_CSS}</style></head><body>"]
    obj = results[0].object if results else ""
    parts.append(f"<h1>{html.escape(title)}</h1><p class='sub'>Object: <b>{html.escape(obj)}</b> &middot; "
                 f"{len(results)} task(s) &middot; run folder <code>{html.escape(str(run_dir))}</code></p>")
    if capture_views:
        parts.append("<h2>Captured views</h2><div class='row'>")
        for p in capture_views:
            parts.append(f"<figure>{_img(p, p.name)}<figcaption>{html.escape(p.stem)}</figcaption></figure>")
        parts.append("</div>")
        if preprocess_summary:
            parts.append(f"<p class='sub'>{html.escape(preprocess_summary)}</p>")
    parts.append(fit_section(history))
    for res, d in zip(results, result_dirs, strict=True):
        parts.append(f"<h2>Task: &ldquo;{html.escape(res.task)}&rdquo;</h2>")
        parts.append(f"<p>Part: <span class='part'>{html.escape(res.part)}</span> "
                     f"<span class='sub'>(chosen by {html.escape(res.part_source)}; "
                     f"{html.escape(res.mode)} query at the {html.escape(res.level)} level; "
                     f"confidence {res.confidence:.2f})</span></p>")
        parts.append(confidence_section(res, d))
        if res.heatmaps:
            parts.append("<div class='row'>")
            for name in res.heatmaps:
                parts.append(f"<figure>{_img(d / name, name)}<figcaption>part relevancy</figcaption></figure>")
            parts.append(colour_bar() + "</div>")
        ext = ", ".join(f"{e * 100:.1f}" for e in res.extents_m)
        origin = np.asarray(res.T_E_O)[:3, 3] * 100
        c = res.counts
        t = res.timings_s
        parts.append("<div class='card'><div><h3>Pose of the part in E (T_E_O)</h3>" + _matrix(res.T_E_O))
        parts.append(f"<p class='sub'>origin {origin[0]:+.1f}, {origin[1]:+.1f}, {origin[2]:+.1f} cm; "
                     f"extents {ext} cm along x<sub>O</sub>, y<sub>O</sub>, z<sub>O</sub></p>")
        if res.T_W_O:
            parts.append("<h3>In the robot base frame (T_W_O, current arm pose)</h3>" + _matrix(res.T_W_O))
        parts.append("</div><div><h3>Numbers</h3><table class='kv'>")
        rows = [("Gaussians", c.gaussians), ("object Gaussians", c.object), ("part Gaussians", c.part),
                ("selection", f"{t.get('select_s', 0):.3f} s"), ("query", f"{t.get('query_s', 0):.3f} s"),
                ("pose", f"{t.get('pose_s', 0):.3f} s")]
        for k, v in rows:
            parts.append(f"<tr><th>{k}</th><td>{v}</td></tr>")
        parts.append("</table><p class='sub'>Files: <code>result.json</code>, <code>part.ply</code> (part in red, "
                     f"object in blue) in <code>{html.escape(str(d.relative_to(run_dir)) if d.is_relative_to(run_dir) else str(d))}</code></p></div></div>")
    parts.append("</body></html>")
    path = run_dir / "report.html"
    atomic_write_bytes(path, "\n".join(parts).encode())
    return path
