"""The RealSense camera (pyrealsense2 is imported here, when the camera is built)."""

from __future__ import annotations

import threading
import time
from collections import deque
from pathlib import Path
from typing import Any

import numpy as np

from gautoao_core.errors import FrameTimeoutError, HardwareError, MissingDependencyError
from gautoao_core.interfaces import Camera
from gautoao_core.types import Frame, Intrinsics

#: Sets skipped while looking for a colour/depth pair stamped together, per read.
MAX_UNMATCHED = 30


def _import_rs() -> Any:
    try:
        import pyrealsense2 as rs
    except ImportError as exc:
        if "libusb" in str(exc):
            raise HardwareError("pyrealsense2 cannot load the system library libusb-1.0; install it "
                                "(Debian/Ubuntu: apt-get install libusb-1.0-0)") from None
        raise MissingDependencyError("pyrealsense2", "realsense", "the realsense camera") from None
    return rs


def attached_serials(rs: Any) -> list[str]:
    """Serial numbers of the RealSense devices attached now."""
    return [d.get_info(rs.camera_info.serial_number) for d in rs.context().query_devices()
            if d.supports(rs.camera_info.serial_number)]


class RealSenseCamera(Camera):
    """Colour (rgb8) + depth (z16) aligned to colour, from a device or a recording."""

    def __init__(self, o: Any) -> None:
        self.o = o
        self.rs = _import_rs()
        self._pipe: Any = None
        self._align: Any = None
        self._filters: list[Any] = []
        self._intr: Intrinsics | None = None
        self._scale = 0.001
        self._serial = ""
        self._model = ""
        self._source: _PlaybackSource | None = None
        self._fps = 30.0
        self._distortion_model = ""
        self._last_pair: tuple[int, int] | None = None

    # ------------------------------------------------------------------ lifecycle
    def _connect(self) -> None:
        rs, o = self.rs, self.o
        if o.playback is not None:
            self._source = _PlaybackSource(self, Path(o.playback))
            try:
                self._source.open()
            except BaseException:
                self._source.close()
                self._source = None
                raise
            return
        serials = attached_serials(rs)
        if not serials:
            raise HardwareError("realsense: no RealSense camera is attached; plug one in (USB 3), check "
                                "`rs-enumerate-devices`, or set playback: to a recording")
        if o.serial and o.serial not in serials:
            raise HardwareError(f"realsense: no camera with serial {o.serial!r}; attached serials: {', '.join(serials)}")
        if not o.serial and len(serials) > 1:
            raise HardwareError(f"realsense: {len(serials)} cameras are attached ({', '.join(serials)}); "
                                "set serial: to the one to use")
        cfg = rs.config()
        cfg.enable_device(o.serial or serials[0])
        dw, dh = o.depth_width or o.width, o.depth_height or o.height
        cfg.enable_stream(rs.stream.color, o.width, o.height, rs.format.rgb8, o.fps)
        cfg.enable_stream(rs.stream.depth, dw, dh, rs.format.z16, o.fps)
        pipe = rs.pipeline()
        try:
            profile = pipe.start(cfg)
        except RuntimeError as exc:
            raise HardwareError(f"realsense: cannot start the camera: {exc}. Check that {o.width}x{o.height} at "
                                f"{o.fps} Hz is supported (`rs-enumerate-devices`)") from None
        self._pipe = pipe
        try:
            dev = profile.get_device()
            self._describe(dev)
            depth_sensor = dev.first_depth_sensor()
            self._scale = float(depth_sensor.get_depth_scale())
            self._set_options(depth_sensor)
            self._set_intrinsics(profile.get_stream(rs.stream.color).as_video_stream_profile())
            self._align = rs.align(rs.stream.color)
            self._filters = self._build_filters()
            for _ in range(o.warmup_frames):
                self._pipe.wait_for_frames(5000)
        except BaseException:
            self._stop_pipe()
            raise

    def _describe(self, dev: Any) -> None:
        rs = self.rs
        if dev.supports(rs.camera_info.serial_number):
            self._serial = dev.get_info(rs.camera_info.serial_number)
        if dev.supports(rs.camera_info.name):
            self._model = dev.get_info(rs.camera_info.name)

    def _set_intrinsics(self, vsp: Any) -> None:
        ci = vsp.get_intrinsics()
        coeffs = [float(c) for c in list(ci.coeffs)[:4]]
        coeffs += [0.0] * (4 - len(coeffs))
        self._intr = Intrinsics(int(ci.width), int(ci.height), float(ci.fx), float(ci.fy), float(ci.ppx),
                                float(ci.ppy), tuple(coeffs))  # type: ignore[arg-type]
        self._distortion_model = str(ci.model)
        self._fps = float(vsp.fps())

    def _set_options(self, sensor: Any) -> None:
        rs, o = self.rs, self.o
        if o.visual_preset is not None and sensor.supports(rs.option.visual_preset):
            sensor.set_option(rs.option.visual_preset, float(getattr(rs.rs400_visual_preset, o.visual_preset)))
        if o.emitter_enabled is not None and sensor.supports(rs.option.emitter_enabled):
            sensor.set_option(rs.option.emitter_enabled, 1.0 if o.emitter_enabled else 0.0)
        if o.laser_power is not None and sensor.supports(rs.option.laser_power):
            rng = sensor.get_option_range(rs.option.laser_power)
            if not rng.min <= o.laser_power <= rng.max:
                raise HardwareError(f"realsense: laser_power {o.laser_power} is outside [{rng.min}, {rng.max}] mW")
            sensor.set_option(rs.option.laser_power, float(o.laser_power))

    def _build_filters(self) -> list[Any]:
        rs, o = self.rs, self.o
        chain: list[Any] = []
        if o.spatial_filter or o.temporal_filter:
            chain.append(rs.disparity_transform(True))  # both filters work best in disparity space
            if o.spatial_filter:
                f = rs.spatial_filter()
                f.set_option(rs.option.filter_magnitude, float(o.spatial_magnitude))
                f.set_option(rs.option.filter_smooth_alpha, float(o.spatial_alpha))
                f.set_option(rs.option.filter_smooth_delta, float(o.spatial_delta))
                f.set_option(rs.option.holes_fill, float(o.spatial_holes_fill))
                chain.append(f)
            if o.temporal_filter:
                f = rs.temporal_filter()
                f.set_option(rs.option.filter_smooth_alpha, float(o.temporal_alpha))
                f.set_option(rs.option.filter_smooth_delta, float(o.temporal_delta))
                f.set_option(rs.option.holes_fill, float(o.temporal_persistence))
                chain.append(f)
            chain.append(rs.disparity_transform(False))
        if o.hole_filling is not None:
            chain.append(rs.hole_filling_filter(int(o.hole_filling)))
        return chain

    def _stop_pipe(self) -> None:
        if self._pipe is not None:
            try:
                self._pipe.stop()
            except RuntimeError:
                pass  # already stopped (device unplugged)
            self._pipe = None

    def _disconnect(self) -> None:
        self._stop_pipe()
        if self._source is not None:
            self._source.close()
            self._source = None

    # ------------------------------------------------------------------ data
    def intrinsics(self) -> Intrinsics:
        self.require_connected()
        assert self._intr is not None
        return self._intr

    def depth_scale(self) -> float:
        return self._scale

    def serial(self) -> str:
        return self._serial

    def read(self, timeout_s: float = 5.0) -> Frame:
        """Next colour/depth pair stamped together, depth filtered and aligned to colour."""
        self.require_connected()
        if self._source is not None:
            return self._source.get(timeout_s)
        if self.o.drain_queue:
            while self._pipe.poll_for_frames():  # drop sets queued before this call
                pass
        deadline = time.monotonic() + timeout_s
        for _ in range(MAX_UNMATCHED + 1):
            try:
                fs = self._pipe.wait_for_frames(max(1, int(1000 * (deadline - time.monotonic()))))
            except RuntimeError as exc:
                if self._serial and self._serial not in attached_serials(self.rs):
                    # Unplugged: retrying cannot help, so this is a fault that stops the capture.
                    raise HardwareError(f"realsense: camera {self._serial} was disconnected; reconnect it "
                                        "(USB 3) and resume") from None
                raise FrameTimeoutError(f"realsense: no frame within {timeout_s:.1f} s ({exc}); check the USB 3 "
                                        "connection and that no other program uses the camera") from None
            t_host = time.monotonic()
            d, c = fs.get_depth_frame(), fs.get_color_frame()
            if not d or not c:
                continue
            pair = (int(d.get_frame_number()), int(c.get_frame_number()))
            # The SDK's syncer may repeat a frame with its neighbour's partner; keep only true pairs.
            if abs(d.get_timestamp() - c.get_timestamp()) > self.sync_tol_ms() or pair == self._last_pair:
                continue
            self._last_pair = pair
            return self._to_frame(fs, t_host)
        raise FrameTimeoutError(f"realsense: no colour/depth pair stamped within {self.sync_tol_ms():.1f} ms of each "
                                f"other in {MAX_UNMATCHED} frame sets (raise sync_tol_s)")

    def sync_tol_ms(self) -> float:
        return 1000.0 * (self.o.sync_tol_s if self.o.sync_tol_s is not None else 0.5 / self._fps)

    def _to_frame(self, fs: Any, t_host: float) -> Frame:
        f = fs
        for filt in self._filters:
            f = filt.process(f)
        aligned = self._align.process(f.as_frameset())
        d, c = aligned.get_depth_frame(), aligned.get_color_frame()
        rgb = np.array(c.get_data(), dtype=np.uint8, copy=True)
        raw = np.asanyarray(d.get_data())
        depth = (raw.astype(np.float32) * np.float32(self._scale)).astype(np.float32)
        assert self._intr is not None
        if rgb.shape[:2] != (self._intr.height, self._intr.width):
            raise HardwareError(f"realsense: colour frame is {rgb.shape[1]}x{rgb.shape[0]}, expected "
                                f"{self._intr.width}x{self._intr.height}")
        meta = {"t_host": t_host, "frame_number": int(c.get_frame_number()),
                "depth_frame_number": int(d.get_frame_number()), "depth_timestamp": d.get_timestamp() / 1000.0,
                "timestamp_domain": str(c.get_frame_timestamp_domain()), "distortion_model": self._distortion_model}
        return Frame(rgb=rgb, depth=depth, K=self._intr.K, timestamp=c.get_timestamp() / 1000.0,
                     serial=self._serial, meta=meta)


class _PlaybackSource:
    """A recording played through its sensors directly, every frame, in order, not in real time.

    The SDK's pipeline syncer drops and repeats frames when a recording plays faster than real
    time, so the sensors are read with callbacks instead: each stream keeps a few pending frames,
    colour and depth stamped together are paired, filtered and aligned in the callback, and the
    result waits in a bounded queue. A full queue blocks the callbacks, which holds the reader back,
    so no frame is lost however slowly ``read()`` is called.
    """

    PENDING = 8  # frames held per stream; the SDK's playback frame pool is small (~32 per stream)
    QUEUE = 4

    def __init__(self, cam: RealSenseCamera, path: Path) -> None:
        self.cam, self.path, self.rs = cam, path, cam.rs
        self._cond = threading.Condition()
        self._pending: dict[Any, deque[Any]] = {}
        self._ready: deque[Frame] = deque()
        self._closing = False
        self._error: BaseException | None = None
        self._sensors: list[Any] = []
        self._dev: Any = None
        self._combine: Any = None
        self._combined: Any = None
        self._pair: tuple[Any, Any] | None = None
        self._last_activity = time.monotonic()

    def open(self) -> None:
        rs, cam = self.rs, self.cam
        if not self.path.is_file():
            raise HardwareError(f"realsense: recording {self.path} does not exist (option playback)")
        try:
            self._dev = rs.context().load_device(str(self.path))
        except RuntimeError as exc:
            raise HardwareError(f"realsense: cannot open recording {self.path}: {exc}") from None
        playback = self._dev.as_playback()
        playback.set_real_time(False)
        cam._describe(self._dev)
        profiles: dict[Any, Any] = {}
        for sensor in self._dev.query_sensors():
            for prof in sensor.get_stream_profiles():
                st = prof.stream_type()
                if st in (rs.stream.color, rs.stream.depth) and st not in profiles:
                    profiles[st] = (sensor, prof)
        if rs.stream.color not in profiles or rs.stream.depth not in profiles:
            raise HardwareError(f"realsense: recording {self.path} needs a colour and a depth stream")
        dsensor, dprof = profiles[rs.stream.depth]
        cam._scale = float(dsensor.as_depth_sensor().get_depth_scale()) if dsensor.is_depth_sensor() else 0.001
        cam._set_intrinsics(profiles[rs.stream.color][1].as_video_stream_profile())
        cam._align = rs.align(rs.stream.color)
        cam._filters = cam._build_filters()
        self._combined = rs.frame_queue(2, keep_frames=True)

        def combine(frame: Any, src: Any) -> None:  # wraps the current pair into one frameset
            assert self._pair is not None
            src.frame_ready(src.allocate_composite_frame(list(self._pair)))

        self._combine = rs.processing_block(combine)
        self._combine.start(self._combined.enqueue)
        self._pending = {rs.stream.color: deque(), rs.stream.depth: deque()}
        by_sensor: dict[int, list[Any]] = {}
        for sensor, prof in profiles.values():
            by_sensor.setdefault(id(sensor), [sensor]).append(prof)
        for sensor, *profs in by_sensor.values():
            sensor.open(profs if len(profs) > 1 else profs[0])
            self._sensors.append(sensor)
        # Start every sensor before the reader runs, or the first frames of the later ones are lost.
        playback.pause()
        for sensor in self._sensors:
            sensor.start(self._on_frame)
        playback.resume()

    def _on_frame(self, frame: Any) -> None:
        rs = self.rs
        try:
            st = frame.get_profile().stream_type()
            with self._cond:
                self._last_activity = time.monotonic()
                q = self._pending.get(st)
                if q is None:
                    return
                while not self._closing and len(q) >= self.PENDING:  # let the other stream catch up
                    self._cond.wait(0.05)
                if self._closing:
                    return
                q.append(frame)
                self._match(rs)
                while not self._closing and len(self._ready) > self.QUEUE:  # back-pressure on the reader
                    self._cond.wait(0.05)
        except BaseException as exc:  # surfaced by get(); never raise into the SDK thread
            with self._cond:
                self._error = exc
                self._cond.notify_all()

    def _match(self, rs: Any) -> None:
        d, c = self._pending[rs.stream.depth], self._pending[rs.stream.color]
        tol = self.cam.sync_tol_ms()
        while d and c:
            td, tc = d[0].get_timestamp(), c[0].get_timestamp()
            if abs(td - tc) <= tol:
                self._pair = (d.popleft(), c.popleft())
                self._combine.invoke(self._pair[1])
                fs = self._combined.wait_for_frame(1000).as_frameset()
                self._pair = None
                self._ready.append(self.cam._to_frame(fs, time.monotonic()))
            elif td < tc:
                d.popleft()  # a depth frame without a colour partner
            else:
                c.popleft()
        self._cond.notify_all()

    def _finished(self) -> bool:
        """The reader reached the end and no callback has run for a while (frames still in flight)."""
        if self._dev is None or self._dev.as_playback().current_status() != self.rs.playback_status.stopped:
            return False
        return time.monotonic() - self._last_activity > 0.25

    def get(self, timeout_s: float) -> Frame:
        deadline = time.monotonic() + timeout_s
        with self._cond:
            while True:
                if self._error is not None:
                    raise HardwareError(f"realsense: playback of {self.path} failed: {self._error}")
                if self._ready:
                    frame = self._ready.popleft()
                    frame.meta["t_host"] = time.monotonic()  # delivered now, not when decoded
                    self._cond.notify_all()
                    return frame
                left = deadline - time.monotonic()
                if self._finished():
                    raise FrameTimeoutError(f"realsense: end of recording {self.path}")
                if left <= 0:
                    raise FrameTimeoutError(f"realsense: no frame from recording {self.path} within {timeout_s:.1f} s")
                self._cond.wait(min(left, 0.05))

    def close(self) -> None:
        with self._cond:
            self._closing = True
            self._cond.notify_all()
        for sensor in self._sensors:
            try:
                sensor.stop()
                sensor.close()
            except RuntimeError:
                pass
        self._sensors = []
        if self._combine is not None:
            self._combine = None
        with self._cond:
            self._pending.clear()
            self._ready.clear()
        self._dev = None
