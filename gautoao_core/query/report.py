"""report.html: one self-contained page (images inlined) with views, heat maps, part, pose, numbers."""

from __future__ import annotations

import base64
import html
from pathlib import Path
from typing import Any

import numpy as np

from ..capture import atomic_write_bytes

_CSS = """
body{font-family:system-ui,-apple-system,Segoe UI,Roboto,sans-serif;margin:2rem auto;max-width:1100px;color:#222}
h1{font-size:1.6rem;margin-bottom:.2rem} h2{font-size:1.25rem;margin-top:2.2rem;border-bottom:1px solid #ddd}
.sub{color:#666;margin-top:0} .part{font-size:1.5rem;font-weight:600;color:#c0392b}
.row{display:flex;flex-wrap:wrap;gap:.6rem} .row figure{margin:0} .row img{height:200px;border-radius:4px}
figcaption{font-size:.8rem;color:#666;text-align:center}
table{border-collapse:collapse;font-size:.9rem} td,th{padding:.25rem .6rem;border-bottom:1px solid #eee;text-align:left}
.mat td{font-family:ui-monospace,Menlo,monospace;text-align:right} .kv th{color:#555;font-weight:500}
.card{display:grid;grid-template-columns:1fr 1fr;gap:1.5rem}
"""


def _img(path: Path, alt: str) -> str:
    data = base64.b64encode(path.read_bytes()).decode()
    return f'<img alt="{html.escape(alt)}" src="data:image/png;base64,{data}">'


def _matrix(T: list[list[float]]) -> str:
    rows = "".join("<tr>" + "".join(f"<td>{v:+.4f}</td>" for v in r) + "</tr>" for r in T)
    return f'<table class="mat">{rows}</table>'


def write_report(run_dir: Path, results: list[dict[str, Any]], result_dirs: list[Path], *,
                 capture_views: list[Path], preprocess_summary: str = "", title: str = "GauTOAO result") -> Path:
    parts = [f"<!doctype html><html><head><meta charset='utf-8'><title>{html.escape(title)}</title>"
             f"<style>{_CSS}</style></head><body>"]
    obj = results[0]["object"] if results else ""
    parts.append(f"<h1>{html.escape(title)}</h1><p class='sub'>Object: <b>{html.escape(obj)}</b> &middot; "
                 f"{len(results)} task(s) &middot; run folder <code>{html.escape(str(run_dir))}</code></p>")
    if capture_views:
        parts.append("<h2>Captured views</h2><div class='row'>")
        for p in capture_views:
            parts.append(f"<figure>{_img(p, p.name)}<figcaption>{html.escape(p.stem)}</figcaption></figure>")
        parts.append("</div>")
        if preprocess_summary:
            parts.append(f"<p class='sub'>{html.escape(preprocess_summary)}</p>")
    for res, d in zip(results, result_dirs, strict=True):
        parts.append(f"<h2>Task: &ldquo;{html.escape(res['task'])}&rdquo;</h2>")
        parts.append(f"<p>Part: <span class='part'>{html.escape(res['part'])}</span> "
                     f"<span class='sub'>(chosen by {html.escape(str(res['part_source']))}; "
                     f"{html.escape(res['mode'])} query at the {html.escape(res['level'])} level; "
                     f"confidence {res['confidence']:.2f})</span></p>")
        if res.get("heatmaps"):
            parts.append("<div class='row'>")
            for name in res["heatmaps"]:
                parts.append(f"<figure>{_img(d / name, name)}<figcaption>part relevancy</figcaption></figure>")
            parts.append("</div>")
        ext = ", ".join(f"{e * 100:.1f}" for e in res["extents_m"])
        origin = np.asarray(res["T_E_O"])[:3, 3] * 100
        c = res["counts"]
        t = res["timings_s"]
        parts.append("<div class='card'><div><h3>Pose of the part in E (T_E_O)</h3>" + _matrix(res["T_E_O"]))
        parts.append(f"<p class='sub'>origin {origin[0]:+.1f}, {origin[1]:+.1f}, {origin[2]:+.1f} cm; "
                     f"extents {ext} cm along x<sub>O</sub>, y<sub>O</sub>, z<sub>O</sub></p>")
        if res.get("T_W_O"):
            parts.append("<h3>In the robot base frame (T_W_O, current arm pose)</h3>" + _matrix(res["T_W_O"]))
        parts.append("</div><div><h3>Numbers</h3><table class='kv'>")
        rows = [("Gaussians", c["gaussians"]), ("object Gaussians", c["object"]), ("part Gaussians", c["part"]),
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
