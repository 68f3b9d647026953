"""Helpers for the sim tests (a module with a unique name: tests/ puts its own folder on sys.path)."""

from __future__ import annotations


def make_devices(reg, camera=None, arm=None):
    """A sim camera (160x120 unless given) and a sim arm from the registry ``reg``."""
    cam_opts = {"width": 160, "height": 120, **(camera or {})}
    return reg.create("camera", "sim", cam_opts), reg.create("arm", "sim", arm or {})
