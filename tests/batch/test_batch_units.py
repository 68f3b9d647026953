"""The batch pieces that need no pipeline run: manifests, retries, run.json, resume refusals."""

from __future__ import annotations

import json

import pytest
from log_capture import log_lines

from gautoao_core.batch import BatchConfig, InProcess, Manifest, attempt, load_manifest, make_backend
from gautoao_core.batch.driver import plan_jobs, run_batch
from gautoao_core.batch.task import CaptureJob
from gautoao_core.config import load_config
from gautoao_core.errors import CaptureError, ConfigError, GautoaoError
from gautoao_core.pipeline import RUN_SCHEMA_VERSION, RunRecord, config_digest, read_run_record


def test_manifest_plain_lines_and_yaml(tmp_path):
    (tmp_path / "list.txt").write_text("# objects\nscans/mug\n\nscans/knife  # the long one\n")
    m = load_manifest(tmp_path / "list.txt")
    assert [c.path for c in m.captures] == [tmp_path / "scans/mug", tmp_path / "scans/knife"]
    (tmp_path / "m.yaml").write_text(
        "config: base.yaml\noverrides: [reconstruct.iterations=50]\nbatch: {num_cpus: 2, num_gpus: 0.5, max_retries: 4}\n"
        "captures:\n  - scans/mug\n  - {path: /data/k, name: knife-1, overrides: [seed=3], tasks: [cut bread, "
        "{task: hand it over, part: handle}]}\n")
    m = load_manifest(tmp_path / "m.yaml")
    assert m.config == tmp_path / "base.yaml" and m.batch.num_cpus == 2 and m.batch.max_retries == 4
    k = m.captures[1]
    assert k.run_name == "knife-1" and k.overrides == ["seed=3"]
    assert [(t.task, t.part) for t in k.tasks] == [("cut bread", None), ("hand it over", "handle")]
    (tmp_path / "bad.yaml").write_text("captures:\n  - {path: a, nmae: x}\n")
    with pytest.raises(ConfigError, match=r"captures\.0\.nmae: unknown key"):
        load_manifest(tmp_path / "bad.yaml")


def test_attempt_retries_transient_errors_only():
    calls = []

    def flaky(x):
        calls.append(x)
        if len(calls) < 3:
            raise OSError("NFS hiccup")
        return x * 2

    out = attempt(flaky, 21, retries=2, backoff_s=0)
    assert out.ok and out.value == 42 and out.attempts == 3
    calls.clear()
    out = attempt(flaky, 1, retries=1, backoff_s=0)
    assert not out.ok and out.error == "OSError: NFS hiccup (after 2 attempts)"

    def bad(_):
        raise CaptureError("frame 3: no depth file\nsecond line")

    out = attempt(bad, 0, retries=5, backoff_s=0)
    assert not out.ok and out.attempts == 1 and out.error == "frame 3: no depth file" and out.detail is None

    def bug(_):
        raise KeyError("x")

    out = attempt(bug, 0, retries=5, backoff_s=0)
    assert not out.ok and out.attempts == 1 and out.error.startswith("KeyError") and "Traceback" in out.detail


def test_in_process_backend_and_none_address():
    b = make_backend("none", BatchConfig())
    assert isinstance(b, InProcess)
    got = list(b.map(lambda x: x + 1, [("a", 1), ("b", 2)]))
    assert [(k, o.value) for k, o in got] == [("a", 2), ("b", 3)]


def test_run_record_is_typed_and_digest_ignores_stages(tmp_path):
    a = load_config(data={"stages": ["preprocess"]})
    assert config_digest(a) == config_digest(load_config(data={"stages": ["query"]}))
    assert config_digest(a) != config_digest(load_config(data={"seed": 1}))
    (tmp_path / "run.json").write_text(json.dumps({"gautoao": "0.1.0", "stages": ["capture"], "timings_s": {"capture": 1.0}}))
    rec = read_run_record(tmp_path)  # a folder written before the digest: no digest, version 1
    assert rec.complete(["capture"]) and not rec.complete(["capture", "query"]) and rec.config_sha256 is None
    (tmp_path / "run.json").write_text(RunRecord(gautoao="9", schema_version=RUN_SCHEMA_VERSION + 1).model_dump_json())
    with pytest.raises(GautoaoError, match="newer than this gautoao"):
        read_run_record(tmp_path)
    assert read_run_record(tmp_path / "absent") is None


def _jobs(tmp_path, overrides=()):
    (tmp_path / "cap").mkdir(exist_ok=True)
    return plan_jobs(Manifest.model_validate({"captures": [{"path": tmp_path / "cap"}]}), tmp_path / "out", overrides)


def test_plan_jobs_validates_configs_and_names(tmp_path):
    (job,) = _jobs(tmp_path, ["reconstruct.iterations=7"])
    assert isinstance(job, CaptureJob) and job.name == "cap" and job.config["query"]["tasks"] is None
    assert job.config["reconstruct"]["iterations"] == 7 and job.config["capture"]["input"] == str(tmp_path / "cap")
    with pytest.raises(ConfigError, match="reconstruct.iterations"):
        _jobs(tmp_path, ["reconstruct.iterations=many"])
    m = Manifest.model_validate({"captures": [{"path": tmp_path / "a" / "cap"}, {"path": tmp_path / "b" / "cap"}]})
    with pytest.raises(GautoaoError, match="share the run folder name 'cap'"):
        plan_jobs(m, tmp_path / "out")


def test_resume_refuses_a_folder_of_another_config(tmp_path):
    (job,) = _jobs(tmp_path)
    run_dir = tmp_path / "out" / "cap"
    run_dir.mkdir(parents=True)
    rec = RunRecord(gautoao="0.1.0", timings_s={"preprocess": 1.0}, config_sha256="0" * 64)
    (run_dir / "run.json").write_text(rec.model_dump_json())
    backend = InProcess(BatchConfig())
    with pytest.raises(GautoaoError, match="exists; pass --resume"):
        run_batch([job], tmp_path / "out", backend)
    with pytest.raises(GautoaoError, match="holds a run of another config"):
        run_batch([job], tmp_path / "out", backend, resume=True)
    assert not (tmp_path / "out" / "summary.json").exists()  # refused before anything ran


def test_without_ray_local_runs_in_process_with_a_note_and_an_address_fails(monkeypatch):
    monkeypatch.setitem(__import__("sys").modules, "ray", None)  # what an install without the extra sees
    with log_lines() as notes:
        assert isinstance(make_backend(None, BatchConfig()), InProcess)
    assert "pip install 'gautoao[ray]'" in notes[0]
    with pytest.raises(GautoaoError, match=r"gautoao\[ray\]"):
        make_backend("10.0.0.5:6379", BatchConfig())


def test_docs_list_every_batch_option():
    from pathlib import Path

    from gautoao_core.batch import LocalCluster

    text = (Path(__file__).resolve().parents[2] / "docs" / "batch.md").read_text()
    for name in BatchConfig.model_fields:
        if name not in ("local", "retry_backoff_s"):
            assert f"| `{name}` |" in text, name
    for name in LocalCluster.model_fields:
        assert f"| `local.{name}` |" in text, name
    assert "retry_backoff_s" in text
