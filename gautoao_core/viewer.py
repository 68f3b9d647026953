"""The live 3D viewer of a built scene (`gautoao view RUN`), on viser (the ``viewer`` extra).

What the browser shows, all in the end-effector frame E (viser's +z up):

* the Gaussians as splats (``/gaussians``), coloured by their fitted colour; the selected part
  tinted (:data:`HIGHLIGHT`, toggle "highlight part") or every Gaussian coloured by the part
  relevancy with the TURBO map (toggle "relevancy colours", normalised inside the object);
* the capture cameras as frustums (``/cameras/<k>``, OpenCV axes as viser expects), the E frame
  (``/E``) and the last answer's part frame T_E_O as axes (``/T_E_O``);
* a GUI panel: object and task text boxes and an "answer" button that answer through
  :meth:`gautoao_core.api.Scene.answer` (nothing is written), and the list of answers so far.

Only :func:`open_viewer` / :class:`Viewer` import viser; without it they raise
MissingDependencyError naming the extra.
"""

from __future__ import annotations

import threading
from typing import Any

import numpy as np

from .api import Answer, Scene
from .errors import GautoaoError, MissingDependencyError

#: RGB in [0, 1] of the selected part when "highlight part" is on.
HIGHLIGHT = np.array([1.0, 0.1, 0.05], np.float32)
#: Vertical field of view (degrees) of the browser's starting camera.
FOV_DEG = 50.0


def _import_viser() -> Any:
    try:
        import viser
    except ImportError:
        raise MissingDependencyError("viser", "viewer", "the live viewer (gautoao view)") from None
    return viser


def _rotation_wxyz(R: np.ndarray) -> np.ndarray:
    """(3, 3) rotation -> (4,) unit quaternion w, x, y, z."""
    from scipy.spatial.transform import Rotation

    x, y, z, w = Rotation.from_matrix(np.asarray(R, np.float64)).as_quat()
    return np.array([w, x, y, z])


def covariances(quats: np.ndarray, scales: np.ndarray) -> np.ndarray:
    """(N, 4) wxyz quaternions and (N, 3) linear scales -> (N, 3, 3) covariances R S^2 R^T."""
    from scipy.spatial.transform import Rotation

    q = np.asarray(quats, np.float64)
    R = Rotation.from_quat(q[:, [1, 2, 3, 0]]).as_matrix()  # scipy wants x, y, z, w
    return np.einsum("nij,nj,nkj->nik", R, np.asarray(scales, np.float64) ** 2, R).astype(np.float32)


def answer_colours(base: np.ndarray, answer: Answer | None, *, highlight: bool, relevancy: bool) -> np.ndarray:
    """(N, 3) float32 splat colours in [0, 1] for the toggles (module docstring)."""
    from .query.answer import heat_colours

    out: np.ndarray = np.asarray(base, np.float32).copy()
    if answer is None:
        return out
    if relevancy:
        r = answer.relevancy
        obj = answer.object_indices
        lo, hi = (float(r[obj].min()), float(r[obj].max())) if len(obj) else (0.0, 1.0)
        norm = np.clip((r - lo) / (hi - lo), 0, 1) if hi > lo else np.zeros_like(r)
        out = (heat_colours(norm) / 255).astype(np.float32)
    if highlight and len(answer.indices):
        out[answer.indices] = 0.25 * out[answer.indices] + 0.75 * HIGHLIGHT
    return out


class Viewer:
    """A viser server showing ``scene``; :meth:`submit` answers a task and updates the view.

    host: the interface to bind (loopback by default: the viewer has no authentication).
    port: the TCP port (viser takes the next free one when it is busy; :attr:`url` has the real one).
    """

    def __init__(self, scene: Scene, *, host: str = "127.0.0.1", port: int = 8080, verbose: bool = False) -> None:
        viser = _import_viser()
        self.scene = scene
        self.host = host
        self.answers: list[Answer] = []
        self.highlight = True
        self.relevancy = False
        self._lock = threading.Lock()  # GUI callbacks run on viser's threads
        try:
            self.server = viser.ViserServer(host=host, port=port, label="GauTOAO", verbose=verbose)
        except OSError as exc:
            raise GautoaoError(f"view: cannot serve on {host}:{port} ({exc.strerror or exc}); pick another --port") from None
        g = scene.gaussians
        self._base_rgb = np.clip(g.rgb, 0, 1).astype(np.float32)
        self._setup_camera()
        self._splats = self.server.scene.add_gaussian_splats(
            "/gaussians", centers=g.means.astype(np.float32), covariances=covariances(g.quats, g.scales),
            rgbs=self._base_rgb, opacities=g.opacities.astype(np.float32)[:, None])
        self._add_cameras()
        size = float(np.ptp(g.means, axis=0).max()) if len(g) else 0.1
        self.server.scene.add_frame("/E", axes_length=0.3 * size, axes_radius=0.01 * size)
        self._part_frame = self.server.scene.add_frame("/T_E_O", axes_length=0.2 * size, axes_radius=0.008 * size,
                                                       visible=False)
        self._add_gui()

    @property
    def url(self) -> str:
        host = self.server.get_host()
        shown = "127.0.0.1" if host in ("0.0.0.0", "") else host
        return f"http://{shown}:{self.server.get_port()}"

    # ------------------------------------------------------------------ scene nodes
    def _setup_camera(self) -> None:
        """Start the browser's camera behind the first capture view, looking at the object's centre
        (:attr:`camera_eye`, :attr:`camera_target`, vertical field of view :data:`FOV_DEG`)."""
        g = self.scene.gaussians
        centre = np.median(g.means, axis=0) if len(g) else np.zeros(3)
        T = self.scene.context.T_E_C
        if len(T):  # 1.5x farther out than camera 0, so its own frustum is in front of the view
            eye = centre + 1.5 * (T[0][:3, 3] - centre)
        else:
            eye = centre + np.array([0.0, -1.0, 0.3]) * max(float(np.ptp(g.means, axis=0).max()), 0.05) * 2.5
        self.camera_eye, self.camera_target = eye.astype(np.float64), centre.astype(np.float64)
        cam = self.server.initial_camera
        cam.position = tuple(float(v) for v in eye)
        cam.look_at = tuple(float(v) for v in centre)
        cam.up = (0.0, 0.0, 1.0)
        cam.fov = float(np.radians(FOV_DEG))
        cam.near = 0.005

    def _add_cameras(self) -> None:
        sc = self.scene.context
        fov = 2 * float(np.arctan(sc.height / 2 / sc.K[1, 1]))
        for k, T in enumerate(sc.T_E_C):
            self.server.scene.add_camera_frustum(
                f"/cameras/{k}", fov=fov, aspect=sc.width / sc.height, scale=0.02, thickness=0.0008,
                color=(90, 90, 90), wxyz=_rotation_wxyz(T[:3, :3]), position=T[:3, 3])

    def _add_gui(self) -> None:
        gui = self.server.gui
        self.object_box = gui.add_text("object", self.scene.description or "")
        tasks = self.scene.configured_tasks()
        self.task_box = gui.add_text("task", tasks[0][0] if tasks else "")
        self.button = gui.add_button("answer")
        self.status = gui.add_markdown("")
        self.highlight_box = gui.add_checkbox("highlight part", self.highlight)
        self.relevancy_box = gui.add_checkbox("relevancy colours", self.relevancy)
        self.history = gui.add_markdown("*no answers yet*")
        self.button.on_click(lambda _event: self.submit_from_gui())
        self.highlight_box.on_update(lambda _event: self.set_toggles(highlight=self.highlight_box.value))
        self.relevancy_box.on_update(lambda _event: self.set_toggles(relevancy=self.relevancy_box.value))

    # ------------------------------------------------------------------ answering
    def submit_from_gui(self) -> Answer | None:
        """Answer the task in the text boxes (the "answer" button); errors go to the panel."""
        try:
            return self.submit(self.object_box.value.strip() or None, self.task_box.value)
        except GautoaoError as exc:
            self.status.content = f"**error:** {exc}"
            return None

    def submit(self, object: str | None, task: str, *, part: str | None = None) -> Answer:
        """Answer ``task`` through the API, show it, and add it to the list of answers."""
        with self._lock:
            ans = self.scene.answer(object, task, part=part)
            self.answers.append(ans)
            self._show(ans)
        return ans

    @property
    def current(self) -> Answer | None:
        return self.answers[-1] if self.answers else None

    def set_toggles(self, *, highlight: bool | None = None, relevancy: bool | None = None) -> None:
        """Switch the part highlight and the relevancy colour map, and redraw."""
        with self._lock:
            if highlight is not None:
                self.highlight = bool(highlight)
            if relevancy is not None:
                self.relevancy = bool(relevancy)
            self._splats.rgbs = self.colours()

    def colours(self) -> np.ndarray:
        """(N, 3) the splat colours shown now."""
        return answer_colours(self._base_rgb, self.current, highlight=self.highlight, relevancy=self.relevancy)

    def _show(self, ans: Answer) -> None:
        self._splats.rgbs = self.colours()
        self._part_frame.wxyz = _rotation_wxyz(ans.T_E_O[:3, :3])
        self._part_frame.position = ans.T_E_O[:3, 3]
        self._part_frame.visible = True
        o = ans.T_E_O[:3, 3] * 100
        self.status.content = (f"**{ans.part}** ({len(ans.indices)} Gaussians, confidence {ans.confidence:.2f}, "
                               f"{ans.timings['total_s'] * 1000:.0f} ms); origin in E [{o[0]:+.1f}, {o[1]:+.1f}, "
                               f"{o[2]:+.1f}] cm")
        rows = [f"- #{i + 1} *{a.task}* -> **{a.part}** ({a.confidence:.2f})" for i, a in enumerate(self.answers)]
        self.history.content = "\n".join(reversed(rows))  # newest first

    def close(self) -> None:
        self.server.stop()


def open_viewer(scene: Scene, *, host: str = "127.0.0.1", port: int = 8080, answer_first: bool = True) -> Viewer:
    """A :class:`Viewer` on ``scene``; with ``answer_first`` it answers the first configured task."""
    v = Viewer(scene, host=host, port=port)
    tasks = scene.configured_tasks()
    if answer_first and tasks:
        v.submit(None, tasks[0][0], part=tasks[0][1])
    return v
