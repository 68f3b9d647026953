"""Packaging facts a fresh install relies on."""

import subprocess
import sys
from pathlib import Path

import tomllib

REPO = Path(__file__).resolve().parents[2]


def test_every_package_folder_is_listed_in_pyproject():
    listed = set(tomllib.loads((REPO / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"])
    found = set()
    for top, name in (("gautoao_core", "gautoao_core"), ("plugins", "gautoao_plugins")):
        for init in (REPO / top).rglob("__init__.py"):
            rel = init.parent.relative_to(REPO / top)
            found.add(".".join([name, *rel.parts]))
    assert found == listed, f"missing from pyproject: {found - listed}; listed but absent: {listed - found}"


def test_import_is_light():
    code = ("import sys, gautoao_core, gautoao_core.interfaces, gautoao_core.config, gautoao_core.cli;"
            "heavy = [m for m in ('torch', 'open3d', 'numba', 'onnxruntime', 'pyrealsense2', 'rtde_receive', 'cv2') "
            "if m in sys.modules]; print(heavy)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"


def test_builtin_plugins_use_the_entry_point_group():
    eps = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]["entry-points"]["gautoao.plugins"]
    for name, target in eps.items():
        folder = REPO / "plugins" / target.split(".", 1)[1].replace(".", "/")
        assert (folder / "__init__.py").exists() or folder.with_suffix(".py").exists(), name
