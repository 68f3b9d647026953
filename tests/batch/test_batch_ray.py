"""`gautoao batch` on a real local Ray cluster (2 CPUs, shared by the tests of this module): a worker
killed mid-task is retried, a bad capture fails alone, `--ray none` gives the same summary, and
`--resume` after the driver was killed finishes the rest without rerunning what was done."""

from __future__ import annotations

import json
import logging
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import ray
from batch_inputs import OBJECTS, SMALL

from gautoao_core.cli import main

pytestmark = pytest.mark.slow
OVERRIDES = [x for o in SMALL for x in ("-o", o)]


@pytest.fixture(scope="module")
def cluster():
    """One local cluster for the module; its address lets a second driver process join it."""
    ray.init(num_cpus=2, include_dashboard=False, object_store_memory=200 * 2**20, log_to_driver=False,
             logging_level=logging.WARNING)
    yield ray.get_runtime_context().gcs_address
    ray.shutdown()


def _summary(out: Path) -> dict:
    return json.loads((out / "summary.json").read_text())


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return True


def _wait(cond, timeout_s: float, what: str) -> None:
    end = time.monotonic() + timeout_s
    while not cond():
        if time.monotonic() > end:
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.05)


def _kill_when_running(run_dir: Path, seen: dict) -> None:
    """SIGKILL the worker process of run_dir's task one second after the task starts."""
    task = run_dir / "task.json"
    _wait(task.exists, 240, f"{task}")
    pid = json.loads(task.read_text())["pid"]
    time.sleep(1.0)
    seen["finished_before_kill"] = (run_dir / "batch.json").exists()
    os.kill(pid, signal.SIGKILL)
    seen["pid"] = pid


@pytest.fixture(scope="module")
def ray_run(cluster, captures, tmp_path_factory):
    """The batch over the three captures and the broken one on Ray, hammer's worker killed mid-task."""
    out = tmp_path_factory.mktemp("ray") / "batch"
    seen: dict = {}
    killer = threading.Thread(target=_kill_when_running, args=(out / "hammer", seen), daemon=True)
    killer.start()
    args = [str(captures[o]) for o in (*OBJECTS, "broken")]
    rc = main(["batch", *args, "--out", str(out), "--ray", cluster, *OVERRIDES])
    killer.join(timeout=5)
    return out, rc, seen


def test_killed_worker_is_retried_and_nothing_is_lost_or_duplicated(ray_run):
    out, rc, seen = ray_run
    assert "pid" in seen and seen["pid"] != os.getpid() and not seen["finished_before_kill"]
    assert not _alive(seen["pid"])
    s = _summary(out)
    assert [c["name"] for c in s["captures"]] == [*OBJECTS, "broken"]  # each once, in manifest order
    assert s["counts"] == {"ok": 3, "failed": 1, "pending": 0} and rc == 1  # the broken capture
    assert s["backend"].startswith("ray")
    retried = json.loads((out / "hammer" / "task.json").read_text())
    assert retried["pid"] != seen["pid"]  # a second attempt ran in another worker
    for c in s["captures"][:3]:
        assert c["status"] == "ok" and len(c["answers"]) >= 2 and set(c["timings_s"]) >= {"preprocess", "reconstruct", "query"}
        assert set(c["evaluation"]) == {"gautoao", "langsplat"} and c["evaluation"]["gautoao"]["n"] > 0
        assert np.asarray(c["answers"][0]["T_E_O"]).shape == (4, 4)
        assert (out / c["name"] / "report.html").exists()
        log = (out / c["name"] / "batch.log").read_text().splitlines()  # written by the worker
        assert "[reconstruct] ..." in log and any(ln.startswith("[query] task '") for ln in log)
    md = (out / "summary.md").read_text()
    assert "| hammer | ok |" in md and "| broken | failed |" in md


def test_bad_capture_fails_alone_with_its_one_line_message(ray_run):
    out, _, _ = ray_run
    broken = _summary(out)["captures"][3]
    assert broken["status"] == "failed" and broken["answers"] == []
    assert "transforms.json" in broken["error"] and "\n" not in broken["error"]
    assert not (out / "broken" / "error.txt").exists()  # bad input is not a bug: no traceback


def test_in_process_gives_the_same_summary_as_ray(ray_run, captures, tmp_path, capsys):
    out, _, _ = ray_run
    args = [str(captures[o]) for o in (*OBJECTS, "broken")]
    assert main(["batch", *args, "--out", str(tmp_path / "b"), "--ray", "none", *OVERRIDES]) == 1
    err = capsys.readouterr().err.splitlines()  # the batch's own lines; each task's go to its batch.log
    assert any(ln.startswith(f"[batch] {OBJECTS[0]}: ok (") for ln in err) and "[reconstruct] ..." not in err
    assert "[reconstruct] ..." in (tmp_path / "b" / OBJECTS[0] / "batch.log").read_text().splitlines()
    a, b = _summary(out), _summary(tmp_path / "b")
    assert b["backend"] == "in-process" and a["counts"] == b["counts"]
    for x, y in zip(a["captures"], b["captures"], strict=True):
        assert (x["name"], x["status"], x["error"]) == (y["name"], y["status"], y["error"])
        assert [(q["task"], q["part"]) for q in x["answers"]] == [(q["task"], q["part"]) for q in y["answers"]]
        for p, q in zip(x["answers"], y["answers"], strict=True):
            np.testing.assert_allclose(p["T_E_O"], q["T_E_O"], atol=1e-6)
            assert p["confidence"] == pytest.approx(q["confidence"], abs=1e-4)
        assert x["evaluation"] == y["evaluation"]


def test_resume_after_the_driver_is_killed_finishes_the_rest(cluster, captures, tmp_path, capsys):
    out = tmp_path / "batch"
    args = [str(captures[o]) for o in OBJECTS]
    cmd = [sys.executable, "-m", "gautoao_core.cli", "batch", *args, "--out", str(out), "--ray", cluster, *OVERRIDES]
    driver = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        _wait(lambda: (out / "summary.json").exists() and _summary(out)["counts"]["ok"] >= 1 or driver.poll() is not None,
              240, "the first capture")
    finally:
        driver.kill()
    _, err = driver.communicate(timeout=30)
    assert _summary(out)["counts"]["ok"] >= 1, err.decode()[-500:]  # the summary was current when it died
    # Ray ends the dead driver's tasks; wait for their workers before the folders are reused
    pids = [json.loads((out / n / "task.json").read_text())["pid"] for n in OBJECTS
            if (out / n / "task.json").exists() and not (out / n / "batch.json").exists()]
    _wait(lambda: not any(_alive(p) for p in pids), 60, "the dead driver's workers to stop")
    done = [n for n in OBJECTS if (out / n / "batch.json").exists()]  # finished: the run folders say so
    assert done and len(done) < 3, f"the driver was to be killed mid-batch: {done}"
    stamps = {n: (out / n / "batch.json").stat().st_mtime_ns for n in done}
    assert main(["batch", *args, "--out", str(out), "--resume", "--ray", cluster, *OVERRIDES]) == 0
    assert f"[batch] resume: {len(done)} of 3 captures are complete" in capsys.readouterr().err
    s = _summary(out)
    assert [c["name"] for c in s["captures"]] == list(OBJECTS) and s["counts"] == {"ok": 3, "failed": 0, "pending": 0}
    assert {n: (out / n / "batch.json").stat().st_mtime_ns for n in done} == stamps  # not run again


def test_eval_on_ray_gives_the_sequential_figures(cluster, tmp_path, capsys):
    tiny = [*OVERRIDES, "-o", "capture.camera.width=64", "-o", "capture.camera.height=48",
            "-o", "capture.trajectory.steps=4"]
    common = ["eval", "--objects", "mug", "--strengths", "ideal", "default", "--json", *tiny]
    assert main([*common, "--out", str(tmp_path / "ray"), "--ray", cluster]) == 0
    on_ray = json.loads(capsys.readouterr().out)
    assert main([*common, "--out", str(tmp_path / "seq")]) == 0
    assert json.loads(capsys.readouterr().out) == on_ray
    a, b = (json.loads((tmp_path / d / "eval.json").read_text()) for d in ("ray", "seq"))
    assert a["summary"] == b["summary"] and a["detail"] == b["detail"] and len(a["detail"]) >= 4
    assert set(on_ray["gautoao"]) == {"ideal", "default"}
