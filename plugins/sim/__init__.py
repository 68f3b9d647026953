"""Built-in plugin module ``sim``: a simulated in-hand world and simulated foundation models.

Everything here is a simulation, named as one, for runs with no robot, camera, GPU or weights,
and with ground truth to measure later stages against:

* camera ``sim``: a D435i-like RGB-D camera rendering a simulated world (:mod:`.camera`);
* arm ``sim``: a UR3-like arm holding one of the library's objects (:mod:`.arm`, :mod:`.objects`);
  camera and arm with the same ``world`` option share one world (:mod:`.scene`);
* segmenter ``sim-sam``, feature extractors ``sim-clip`` and ``sim-dino``: ground-truth labels
  corrupted like the real models err (:mod:`.models`).

Importing this module is cheap: open3d and OpenCV load when a component is built or used.
"""

from gautoao_core.hookspec import hookimpl
from gautoao_core.registry import ComponentSpec

from .arm import SimArmOptions
from .camera import SimCameraOptions
from .models import SimClipOptions, SimDinoOptions, SimSamOptions


def _camera(o: SimCameraOptions):
    from .camera import SimCamera

    return SimCamera(o)


def _arm(o: SimArmOptions):
    from .arm import SimArm

    return SimArm(o)


def _sam(o: SimSamOptions):
    from .models import SimSam

    return SimSam(o)


def _clip(o: SimClipOptions):
    from .models import SimClip

    return SimClip(o)


def _dino(o: SimDinoOptions):
    from .models import SimDino

    return SimDino(o)


def _check_open3d() -> str | None:
    import importlib.util

    if importlib.util.find_spec("open3d") is None:
        return "needs the package 'open3d' (pip install open3d) to ray-cast the scene"
    return None


@hookimpl
def gautoao_components():
    return [
        ComponentSpec(kind="camera", name="sim", options=SimCameraOptions, factory=_camera, check=_check_open3d,
                      summary="Simulation: D435i-like RGB-D camera rendering a sim world, with ground-truth labels"),
        ComponentSpec(kind="arm", name="sim", options=SimArmOptions, factory=_arm,
                      summary="Simulation: UR3-like arm holding a sim object, with kinematic and hand-eye error"),
        ComponentSpec(kind="segmenter", name="sim-sam", options=SimSamOptions, factory=_sam,
                      summary="Simulation of SAM: three-level masks from ground-truth labels, with realistic errors"),
        ComponentSpec(kind="feature_extractor", name="sim-clip", options=SimClipOptions, factory=_clip,
                      summary="Simulation of CLIP: hashed text embeddings, per-mask embeddings from labels, noisy"),
        ComponentSpec(kind="feature_extractor", name="sim-dino", options=SimDinoOptions, factory=_dino,
                      summary="Simulation of DINO: dense instance-grouping features from labels, noisy"),
    ]
