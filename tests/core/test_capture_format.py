import json

import numpy as np
import pytest

from gautoao_core.capture import CaptureWriter, depth_from_png, depth_to_png, read_capture
from gautoao_core.errors import CaptureError
from gautoao_core.geometry import CV_TO_GL, invert, make_T, rotvec_to_matrix
from gautoao_core.truth import GroundTruthInfo
from gautoao_core.types import ArmState, Frame, Intrinsics

INTR = Intrinsics(16, 12, 20.0, 21.0, 8.0, 6.0)


def _T_W_C():
    return make_T(rotvec_to_matrix([0.1, -0.2, 0.3]), [0.4, 0.0, 0.3])


def _write(root, n=3, labels=False):
    w = CaptureWriter(root, INTR, _T_W_C(), sources={"camera": {"plugin": "mock"}},
                      ground_truth=GroundTruthInfo(object="mug", parts={10: "handle"}) if labels else None)
    rng = np.random.default_rng(0)
    for i in range(n):
        rgb = rng.integers(0, 255, (12, 16, 3), dtype=np.uint8)
        depth = rng.uniform(0.3, 1.0, (12, 16)).astype(np.float32)
        depth[0, 0] = 0.0
        depth[0, 1] = np.nan
        lab = np.full((12, 16), 10, np.uint8) if labels else None
        T_W_E = make_T(rotvec_to_matrix([0, 0, 0.3 * i]), [0.1 * i, 0, 0.5])
        w.write_frame(Frame(rgb, depth, INTR.K, 10.0 + i, "cam", labels=lab),
                      ArmState(T_W_E, np.arange(6) * 0.1 * i, 100.0 + i), extra={"target": i})
    return w


def test_roundtrip(tmp_path):
    _write(tmp_path / "c", labels=True)
    cap = read_capture(tmp_path / "c")
    assert len(cap) == 3 and cap.intrinsics == INTR and cap.has_arm_poses
    f = cap.frames[2]
    assert np.allclose(f.T_E_C, invert(f.T_W_E) @ _T_W_C())
    assert f.t_cam == 12.0 and f.t_arm == 102.0 and f.extra["target"] == 2
    d = cap.load_depth(2)
    assert d.dtype == np.float32 and d[0, 0] == 0 and d[0, 1] == 0  # NaN stored as "no reading"
    assert cap.load_labels(0)[3, 3] == 10 and cap.ground_truth.object == "mug"
    tf = json.loads((tmp_path / "c" / "transforms.json").read_text())
    # nerfstudio: OpenGL camera axes
    assert np.allclose(np.array(tf["frames"][2]["transform_matrix"]), f.T_E_C @ CV_TO_GL)
    assert tf["fl_y"] == 21.0 and tf["frames"][0]["depth_file_path"] == "depth/frame_00000.png"


def test_depth_png_millimetres():
    d = np.array([[0.0, 0.0015, 1.2344, 70.0, np.nan]], np.float32)
    raw = depth_to_png(d)
    assert raw.dtype == np.uint16 and raw.tolist() == [[0, 2, 1234, 0, 0]]
    assert np.allclose(depth_from_png(raw), [[0, 0.002, 1.234, 0, 0]], atol=1e-6)


def test_no_temp_files_left(tmp_path):
    _write(tmp_path / "c")
    assert not [p for p in (tmp_path / "c").rglob("*") if p.name.endswith(".tmp")]


def test_refuses_to_overwrite_and_resumes(tmp_path):
    _write(tmp_path / "c", n=2)
    with pytest.raises(CaptureError, match="--resume"):
        CaptureWriter(tmp_path / "c", INTR, _T_W_C())
    w = CaptureWriter(tmp_path / "c", INTR, _T_W_C(), resume=True)
    assert w.n_frames == 2 and w.completed_targets() == {0, 1}
    with pytest.raises(CaptureError, match="intrinsics differ"):
        CaptureWriter(tmp_path / "c", Intrinsics(16, 12, 1, 1, 1, 1), _T_W_C(), resume=True)


def _corrupt(root, what):
    tf_path = root / "transforms.json"
    tf = json.loads(tf_path.read_text())
    if what == "missing":
        (root / "images" / "frame_00001.png").unlink()
    elif what == "size":
        import cv2
        cv2.imwrite(str(root / "depth" / "frame_00001.png"), np.zeros((5, 5), np.uint16))
    elif what == "truncated":
        p = root / "images" / "frame_00001.png"
        p.write_bytes(p.read_bytes()[:60])
    elif what == "nonrigid":
        tf["frames"][1]["transform_matrix"][0][0] = 2.0
    elif what == "nan":
        tf["frames"][1]["transform_matrix"][1][3] = float("nan")
    elif what == "inconsistent":
        tf["frames"][1]["transform_matrix"][0][3] += 0.01
    elif what == "count":  # two frames fewer: not what a crash leaves (see test_crash_state_reads_as_last_commit)
        tf["frames"] = tf["frames"][:1]
    elif what == "json":
        tf_path.write_text("{ not json")
        return
    elif what == "depth8bit":
        import cv2
        cv2.imwrite(str(root / "depth" / "frame_00001.png"), np.zeros((12, 16), np.uint8))
    tf_path.write_text(json.dumps(tf))


@pytest.mark.parametrize("what, words", [
    ("missing", "frame 1 (images/frame_00001.png): image file"),
    ("size", "frame 1 (images/frame_00001.png): depth file frame_00001.png is 5x5"),
    ("truncated", "frame 1 (images/frame_00001.png): image file frame_00001.png is unreadable"),
    ("nonrigid", "frame 1 (images/frame_00001.png): transform_matrix: not a rigid"),
    ("nan", "frame 1 (images/frame_00001.png): transform_matrix: contains NaN"),
    ("inconsistent", "frame 1 (images/frame_00001.png): transform_matrix disagrees"),
    ("count", "lists 1 frames but gautoao_capture.json has 3"),
    ("json", "not valid JSON"),
    ("depth8bit", "expected 16-bit PNG"),
])
def test_reader_rejects_inconsistent_folders(tmp_path, what, words):
    root = tmp_path / "c"
    _write(root)
    _corrupt(root, what)
    with pytest.raises(CaptureError) as exc:
        read_capture(root)
    assert words in str(exc.value)


def test_plain_nerfstudio_folder(tmp_path):
    import cv2
    root = tmp_path / "ns"
    (root / "images").mkdir(parents=True)
    c2w_cv = make_T(rotvec_to_matrix([0.0, 0.5, 0.0]), [0.2, 0.1, -0.4])
    cv2.imwrite(str(root / "images" / "a.png"), np.zeros((12, 16, 3), np.uint8))
    tf = {"fl_x": 20, "fl_y": 20, "cx": 8, "cy": 6, "w": 16, "h": 12,
          "frames": [{"file_path": "images/a.png", "transform_matrix": (c2w_cv @ CV_TO_GL).tolist()}]}
    (root / "transforms.json").write_text(json.dumps(tf))
    cap = read_capture(root)
    assert not cap.has_arm_poses and cap.T_W_C is None
    assert np.allclose(cap.frames[0].T_E_C, c2w_cv)
    assert cap.load_depth(0).shape == (12, 16)


def test_crash_state_reads_as_the_last_commit(tmp_path):
    """Killed between a frame's sidecar write and transforms.json (the commit record): the frame
    does not exist yet, and the capture reads as its committed frames."""
    root = tmp_path / "c"
    _write(root)
    tf = json.loads((root / "transforms.json").read_text())
    tf["frames"] = tf["frames"][:2]
    (root / "transforms.json").write_text(json.dumps(tf))
    cap = read_capture(root)
    assert len(cap) == 2 and cap.uncommitted == 1
    w = CaptureWriter(root, INTR, _T_W_C(), resume=True)  # the resume rewrites the sidecar without it
    assert w.n_frames == 2 and w.completed_targets() == {0, 1}
    side = json.loads((root / "gautoao_capture.json").read_text())
    assert [f["name"] for f in side["frames"]] == ["frame_00000", "frame_00001"]
    assert not (root / "images" / "frame_00002.png").exists()  # the uncommitted frame's files are gone
    assert read_capture(root).uncommitted == 0


# ----------------------------------------------------------------------------- malformed input, through the CLI
def _edit_json(path, edit):
    data = json.loads(path.read_text())
    data = edit(data) or data
    path.write_text(json.dumps(data))


def _set_frame(key, value, frame=1, file="transforms.json"):
    def edit(root):
        _edit_json(root / file, lambda d: d["frames"][frame].__setitem__(key, value))
    return edit


def _outside(root):
    other = root.parent / "other"
    other.mkdir()
    (other / "x.png").write_bytes((root / "images" / "frame_00001.png").read_bytes())
    return other / "x.png"


def _symlink_out(root):
    target = _outside(root)
    (root / "images" / "frame_00001.png").unlink()
    (root / "images" / "frame_00001.png").symlink_to(target)


def _foreign_label_id(root):
    import cv2
    cv2.imwrite(str(root / "labels" / "frame_00001.png"), np.full((12, 16), 13, np.uint8))


MALFORMED = {
    "depth_scale text": (lambda r: _edit_json(r / "gautoao_capture.json", lambda d: d.__setitem__("depth_scale", "abc")),
                         "gautoao_capture.json: depth_scale is 'abc', not a positive number of metres per depth unit"),
    "depth_scale zero": (lambda r: _edit_json(r / "gautoao_capture.json", lambda d: d.__setitem__("depth_scale", 0)),
                         "depth_scale is 0, not a positive number"),
    "depth_scale negative": (lambda r: _edit_json(r / "gautoao_capture.json", lambda d: d.__setitem__("depth_scale", -1)),
                             "depth_scale is -1, not a positive number"),
    "k1 text": (lambda r: _edit_json(r / "transforms.json", lambda d: d.__setitem__("k1", "abc")),
                "transforms.json: bad camera value"),
    "file_path number": (_set_frame("file_path", 123), "frame 1: file_path is 123, not a file path"),
    "sidecar frame not an object": (lambda r: _edit_json(r / "gautoao_capture.json",
                                                         lambda d: d["frames"].__setitem__(1, "frame")),
                                    "frame 1 (images/frame_00001.png): its record in gautoao_capture.json is str"),
    "joints text": (_set_frame("joints", "abc", file="gautoao_capture.json"),
                    "frame 1 (images/frame_00001.png): sidecar joints is 'abc', not a list of angles"),
    "labels.json a list": (lambda r: (r / "labels.json").write_text("[1, 2]"), "labels.json: expected an object, got list"),
    "labels parts a list": (lambda r: _edit_json(r / "labels.json", lambda d: d.__setitem__("parts", ["handle"])),
                            "labels.json: 'parts' must be an object {id: name}, got list"),
    "file_path escapes": (_set_frame("file_path", "../other/x.png"),
                          "frame 1: file_path '../other/x.png' leads outside the capture folder"),
    "file_path absolute": (lambda r: _set_frame("file_path", str(_outside(r)))(r), "frame 1: file_path '/"),
    "depth_file_path escapes": (_set_frame("depth_file_path", "../other/x.png"),
                                "frame 1 (images/frame_00001.png): depth_file_path '../other/x.png' leads outside"),
    "image symlinked outside": (_symlink_out, "frame 1: file_path 'images/frame_00001.png' leads outside the capture "
                                              "folder through a symlink"),
    "duplicated frame name": (lambda r: (_set_frame("file_path", "images/frame_00000.png")(r),
                                         _set_frame("name", "frame_00000", file="gautoao_capture.json")(r)),
                              "frame 1 (images/frame_00000.png): frame name 'frame_00000' is also the name of frame 0"),
    "label id not in labels.json": (_foreign_label_id, "frame 1 (images/frame_00001.png): labels file frame_00001.png "
                                                       "has ids [13] that labels.json does not list"),
}


@pytest.mark.parametrize("case", list(MALFORMED))
def test_malformed_capture_exits_2_naming_the_problem(tmp_path, capsys, case):
    from gautoao_core.cli import main

    spoil, words = MALFORMED[case]
    root = tmp_path / "c"
    _write(root, labels=True)
    spoil(root)
    cfg = tmp_path / "run.yaml"
    cfg.write_text(f"name: t\nstages: [capture]\ncapture: {{input: {root}}}\n")
    # -q: the stage lines stay out, so stderr holds the error alone
    assert main(["-q", "run", str(cfg), "--out", str(tmp_path / "run")]) == 2
    err = capsys.readouterr().err
    assert words in err and len(err.strip().splitlines()) == 1, err
