"""A throwaway plugin distribution, installed for real, is discovered by `gautoao plugins` and used by `run`."""

import json
import os
import subprocess
import sys
import textwrap

import pytest

PLUGIN = '''
import numpy as np
from pydantic import Field
from gautoao_core.hookspec import hookimpl
from gautoao_core.interfaces import Camera
from gautoao_core.registry import ComponentSpec, PluginOptions
from gautoao_core.types import Frame, Intrinsics


class AcmeOptions(PluginOptions):
    shade: int = Field(77, ge=0, le=255, description="Grey level of every pixel.")


class AcmeCamera(Camera):
    def __init__(self, o):
        self.o = o
    def _connect(self): pass
    def _disconnect(self): pass
    def intrinsics(self):
        return Intrinsics(8, 6, 10.0, 10.0, 4.0, 3.0)
    def T_W_C(self):
        return np.eye(4)
    def read(self, timeout_s=5.0):
        self.require_connected()
        return Frame(np.full((6, 8, 3), self.o.shade, np.uint8), np.full((6, 8), 0.4, np.float32),
                     self.intrinsics().K, 0.0, "acme-1")


@hookimpl
def gautoao_components():
    return [ComponentSpec("camera", "acme", AcmeOptions, AcmeCamera, "ACME grey camera")]
'''


@pytest.fixture(scope="module")
def site(tmp_path_factory):
    src = tmp_path_factory.mktemp("src")
    (src / "acme_gautoao").mkdir()
    (src / "acme_gautoao" / "__init__.py").write_text(PLUGIN)
    (src / "pyproject.toml").write_text(textwrap.dedent('''
        [build-system]
        requires = ["setuptools"]
        build-backend = "setuptools.build_meta"
        [project]
        name = "acme-gautoao"
        version = "0.0.1"
        [project.entry-points."gautoao.plugins"]
        acme = "acme_gautoao"
        [tool.setuptools]
        packages = ["acme_gautoao"]
    '''))
    target = tmp_path_factory.mktemp("site")
    subprocess.run([sys.executable, "-m", "pip", "install", "--no-deps", "--no-build-isolation", "--no-index",
                    "--quiet", "--target", str(target), str(src)], check=True, capture_output=True)
    return target


def _gautoao(site, *args, cwd=None):
    env = {**os.environ, "PYTHONPATH": str(site) + os.pathsep + os.environ.get("PYTHONPATH", ""),
           "GAUTOAO_NO_PROGRESS": "1"}
    return subprocess.run([sys.executable, "-m", "gautoao_core.cli", *args], env=env, cwd=cwd,
                          capture_output=True, text=True, timeout=300)


def test_discovered_by_plugins_command(site):
    r = _gautoao(site, "plugins", "--json")
    assert r.returncode == 0, r.stderr
    rows = {(x["kind"], x["name"]): x for x in json.loads(r.stdout)}
    row = rows[("camera", "acme")]
    assert row["distribution"] == "acme-gautoao" and row["available"] and row["summary"] == "ACME grey camera"
    assert set(row) == {"kind", "name", "distribution", "summary", "available", "reason"}


def test_used_by_run(site, tmp_path):
    cfg = tmp_path / "c.yaml"
    cfg.write_text(textwrap.dedent('''
        stages: [capture]
        capture:
          camera: {plugin: acme, shade: 201}
          arm: {plugin: replay-free-arm}
    '''))
    # an unknown arm is reported with the installed names, exit 2
    r = _gautoao(site, "run", str(cfg), "--out", str(tmp_path / "run"))
    assert r.returncode == 2 and "capture.arm.plugin" in r.stderr
    cfg.write_text(cfg.read_text().replace("replay-free-arm", "sim") +
                   "  trajectory: {steps: 2, tilt_joint: null, wrist_start_deg: 0, wrist_stop_deg: 10}\n"
                   "  loop: {settle_s: 0, poll_s: 0, frames_per_pose: 1}\n")
    r = _gautoao(site, "run", str(cfg), "--out", str(tmp_path / "run"))
    assert r.returncode == 0, r.stderr
    import cv2
    img = cv2.imread(str(tmp_path / "run" / "capture" / "images" / "frame_00001.png"))
    assert img is not None and int(img[0, 0, 0]) == 201  # frames came from the third-party camera
