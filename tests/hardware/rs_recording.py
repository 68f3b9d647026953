"""Write small RealSense recordings with the SDK's software_device (no camera needed).

``record(path, colors, depths, ...)`` makes a colour (rgb8) + depth (z16) device, sets the
depth->colour extrinsics explicitly to identity (the SDK default rotation is all zeros), records
every frame with ``rs.recorder`` and closes the file. Frame i gets timestamp ``t0_ms + i * period``
on both streams, so colour i and depth i are a true pair.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np


def _intrinsics(rs, w: int, h: int, f: float, coeffs: list[float]):
    i = rs.intrinsics()
    i.width, i.height, i.fx, i.fy, i.ppx, i.ppy = w, h, f, f * 1.01, w / 2 - 0.5, h / 2 + 0.25
    i.model = rs.distortion.brown_conrady
    i.coeffs = list(coeffs)
    return i


def record(path: Path, colors: list[np.ndarray], depths: list[np.ndarray], *, serial: str = "SW-0001",
           fps: int = 30, depth_units: float = 0.001, f: float = 50.0,
           coeffs: tuple[float, ...] = (0.1, -0.05, 0.001, 0.002, 0.0), t0_ms: float = 1000.0) -> dict:
    """Record colour uint8 HxWx3 and depth uint16 HxW frames; returns the intrinsics used."""
    import pyrealsense2 as rs

    h, w = colors[0].shape[:2]
    dev = rs.software_device()
    dev.register_info(rs.camera_info.serial_number, serial)
    dev.register_info(rs.camera_info.name, "software D435i stand-in")
    depth_s = dev.add_sensor("Depth")
    color_s = dev.add_sensor("Color")
    vs = rs.video_stream()
    vs.type, vs.index, vs.uid, vs.width, vs.height, vs.fps = rs.stream.depth, 0, 0, w, h, fps
    vs.bpp, vs.fmt, vs.intrinsics = 2, rs.format.z16, _intrinsics(rs, w, h, f, list(coeffs))
    dprof = depth_s.add_video_stream(vs)
    cs = rs.video_stream()
    cs.type, cs.index, cs.uid, cs.width, cs.height, cs.fps = rs.stream.color, 0, 1, w, h, fps
    cs.bpp, cs.fmt, cs.intrinsics = 3, rs.format.rgb8, _intrinsics(rs, w, h, f, list(coeffs))
    cprof = color_s.add_video_stream(cs)
    depth_s.add_read_only_option(rs.option.depth_units, depth_units)
    ext = rs.extrinsics()
    ext.rotation = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]  # the default is all zeros
    ext.translation = [0.0, 0.0, 0.0]
    dprof.register_extrinsics_to(cprof, ext)
    rec = rs.recorder(str(path), dev)
    depth_s.open(dprof)
    color_s.open(cprof)
    depth_s.start(lambda f: None)
    color_s.start(lambda f: None)
    period = 1000.0 / fps
    for i, (c, d) in enumerate(zip(colors, depths, strict=True)):
        for sensor, prof, img, bpp in ((depth_s, dprof, d, 2), (color_s, cprof, c, 3)):
            fr = rs.software_video_frame()
            fr.pixels = np.ascontiguousarray(img)
            fr.bpp, fr.stride = bpp, bpp * w
            fr.timestamp = t0_ms + i * period
            fr.domain = rs.timestamp_domain.hardware_clock
            fr.frame_number = i
            fr.profile = prof.as_video_stream_profile()
            sensor.on_video_frame(fr)
        time.sleep(0.005)
    for s in (depth_s, color_s):
        s.stop()
        s.close()
    del rec  # closing the recorder writes the file
    return {"width": w, "height": h, "fx": f, "fy": f * 1.01, "cx": w / 2 - 0.5, "cy": h / 2 + 0.25,
            "coeffs": coeffs, "t0_ms": t0_ms, "period_ms": period}
