"""The openai part selector and the fallback chain against a local OpenAI-compatible server."""

from __future__ import annotations

import json
import time

import pytest
from fake_chat_server import Reply, make_openai
from pydantic import ValidationError

from gautoao_core.errors import SelectionError
from gautoao_core.selection import select_part

SUNFLOWER = "a bouquet of sunflowers"
VOCAB = ["blossoms", "stems", "leaves"]
KEY_ENV = "GAUTOAO_TEST_LLM_KEY"
SECRET = "sk-test-SECRET-0123456789abcdef"


def read_log(path):
    return [json.loads(line) for line in path.read_text().splitlines()]


def test_registry_lists_the_three_selectors(registry):
    assert registry.names("part_selector") == ["expert", "fixed", "openai"]


def test_success_sends_a_chat_completion_and_maps_to_the_vocabulary(registry, server, tmp_path, monkeypatch):
    monkeypatch.setenv(KEY_ENV, SECRET)
    server.script = [Reply("Stems.")]
    sel = make_openai(registry, server, api_key_env=KEY_ENV)
    log = tmp_path / "selection.jsonl"
    ans = select_part([("openai", sel)], SUNFLOWER, "put it into the vase", VOCAB, None, log)
    assert ans.part == "stems"
    assert ans.raw == "Stems."
    assert ans.source == "openai:test-model"
    (req,) = server.requests
    assert req["path"] == "/v1/chat/completions"
    assert req["headers"]["Authorization"] == f"Bearer {SECRET}"
    body = req["json"]
    assert body["model"] == "test-model" and body["temperature"] == 0.0
    question = body["messages"][-1]["content"]
    assert SUNFLOWER in question and "put it into the vase" in question
    assert "blossoms, stems, leaves" in question  # the vocabulary is offered
    records = read_log(log)
    assert [r["event"] for r in records] == ["exchange", "result"]
    ex = records[0]
    assert ex["verdict"] == "accepted" and ex["raw"] == "Stems." and ex["part"] == "stems"
    assert question in ex["prompt"] and ex["seconds"] >= 0
    assert ex["transport"][0]["status"] == 200
    assert SECRET not in log.read_text()


def test_local_server_needs_no_key_and_gets_no_authorization_header(registry, server):
    server.script = [Reply("blossoms")]
    sel = make_openai(registry, server)
    assert sel.select(SUNFLOWER, "enjoy it").part == "blossoms"
    assert "Authorization" not in server.requests[0]["headers"]


def test_custom_prompt_template_is_used(registry, server):
    server.script = [Reply("handle")]
    sel = make_openai(registry, server, prompt_template="O={object}; T={task}{vocabulary}", system_prompt="")
    sel.select("a mug", "hang it on a hook", ["handle", "body"])
    msgs = server.requests[0]["json"]["messages"]
    assert msgs == [{"role": "user", "content": "O=a mug; T=hang it on a hook Choose one of: handle, body."}]


@pytest.mark.parametrize("template, problem", [
    ("Object {object}, task {task}, {colour}", "unknown placeholders"),
    ("Which part of {object}?", "must contain"),
    ("broken {object", "not a valid format string"),
])
def test_bad_prompt_templates_are_refused(registry, template, problem):
    with pytest.raises(ValidationError, match=problem):
        registry.create("part_selector", "openai", {"prompt_template": template})


def test_timeout_is_retried_then_falls_back_to_expert(registry, server, tmp_path):
    server.script = [Reply("stems", delay_s=3.0), Reply("stems", delay_s=3.0)]
    sel = make_openai(registry, server, timeout_s=0.25, retries=1, backoff_s=0.01)
    expert = registry.create("part_selector", "expert", {})
    log = tmp_path / "selection.jsonl"
    t0 = time.perf_counter()
    ans = select_part([("openai", sel), ("expert", expert)], SUNFLOWER, "put it into the vase", VOCAB, None, log)
    elapsed = time.perf_counter() - t0
    assert ans.part == "stems" and ans.source == "expert"
    assert len(server.requests) == 2  # first try + one retry, then the chain moved on
    assert elapsed < 2.5  # bounded by timeout x attempts, not by the server's delay
    first = read_log(log)[0]
    assert first["selector"] == "openai" and first["verdict"] == "error"
    assert "timeout" in first["reason"]
    assert [t.get("error", "") for t in first["transport"]] == ["timeout after 0.25 s"] * 2


def test_garbage_answers_are_retried_with_feedback_then_fall_back(registry, server, tmp_path):
    server.script = [Reply("I think the robot should use the stems of the flowers."), Reply("")]
    sel = make_openai(registry, server)
    expert = registry.create("part_selector", "expert", {})
    log = tmp_path / "selection.jsonl"
    ans = select_part([("openai", sel), ("expert", expert)], SUNFLOWER, "enjoy it", VOCAB, None, log, attempts=2)
    assert ans.part == "blossoms" and ans.source == "expert"
    assert len(server.requests) == 2
    retry_msgs = server.requests[1]["json"]["messages"]
    assert "could not be used" in retry_msgs[-1]["content"]  # the second ask says why
    verdicts = [(r["selector"], r["verdict"]) for r in read_log(log) if r["event"] == "exchange"]
    assert verdicts == [("openai", "rejected"), ("openai", "rejected"), ("expert", "accepted")]


def test_unknown_part_is_rejected_and_a_valid_retry_is_accepted(registry, server, tmp_path):
    server.script = [Reply("Roots"), Reply("the flower heads")]
    sel = make_openai(registry, server)
    log = tmp_path / "selection.jsonl"
    ans = select_part([sel], SUNFLOWER, "enjoy it", VOCAB, {"blossoms": ["flower head", "bloom"]}, log)
    assert ans.part == "blossoms"  # synonym + plural mapped to the canonical name
    first = read_log(log)[0]
    assert first["verdict"] == "rejected" and "not a known part" in first["reason"]


@pytest.mark.parametrize("status", [500, 429, 503])
def test_server_errors_are_retried(registry, server, tmp_path, status):
    server.script = [Reply(status=status, body='{"error": {"message": "busy"}}', headers={"Retry-After": "0"}),
                     Reply("leaves")]
    sel = make_openai(registry, server, retries=2, backoff_s=0.01)
    log = tmp_path / "selection.jsonl"
    ans = select_part([sel], SUNFLOWER, "strip the leaves", VOCAB, None, log)
    assert ans.part == "leaves"
    assert len(server.requests) == 2
    transport = read_log(log)[0]["transport"]
    assert [t["status"] for t in transport] == [status, 200]
    assert "busy" in transport[0]["error"]


def test_retries_are_bounded(registry, server):
    server.script = [Reply(status=500, body="{}")] * 5
    sel = make_openai(registry, server, retries=2, backoff_s=0.0)
    with pytest.raises(SelectionError, match="failed after 3 attempt"):
        sel.select(SUNFLOWER, "enjoy it")
    assert len(server.requests) == 3


def test_client_errors_are_not_retried(registry, server, monkeypatch):
    monkeypatch.setenv(KEY_ENV, SECRET)
    server.script = [Reply(status=401, body='{"error": {"message": "invalid key {auth}"}}'), Reply("stems")]
    sel = make_openai(registry, server, api_key_env=KEY_ENV, retries=3)
    with pytest.raises(SelectionError) as info:
        sel.select(SUNFLOWER, "enjoy it")
    assert len(server.requests) == 1
    assert KEY_ENV in str(info.value) and SECRET not in str(info.value)


def test_missing_api_key_env_gives_a_clear_error_and_sends_nothing(registry, server, tmp_path, monkeypatch):
    monkeypatch.delenv(KEY_ENV, raising=False)
    sel = make_openai(registry, server, api_key_env=KEY_ENV)
    with pytest.raises(SelectionError, match=rf"environment variable {KEY_ENV} .*not set.*api_key_env: null"):
        sel.select(SUNFLOWER, "enjoy it")
    expert = registry.create("part_selector", "expert", {})
    ans = select_part([sel, expert], SUNFLOWER, "enjoy it", VOCAB, None, tmp_path / "log.jsonl")
    assert ans.source == "expert"
    assert server.requests == []


def test_malformed_response_falls_back(registry, server, tmp_path):
    server.script = [Reply(body="<html>not json</html>")]
    sel = make_openai(registry, server)
    fixed = registry.create("part_selector", "fixed", {"part": "leaf"})
    ans = select_part([sel, ("fixed", fixed)], SUNFLOWER, "enjoy it", VOCAB, None, tmp_path / "log.jsonl")
    assert ans.part == "leaves" and ans.source == "fixed"


def test_the_key_never_reaches_the_log_or_the_error(registry, server, tmp_path, monkeypatch):
    monkeypatch.setenv(KEY_ENV, SECRET)
    # A hostile server echoes the Authorization header in an error body and in its answers.
    server.script = [Reply(status=500, body='{"error": {"message": "upstream failed for {auth}"}}'),
                     Reply("key {auth}"), Reply("{auth}")]
    sel = make_openai(registry, server, api_key_env=KEY_ENV, retries=1, backoff_s=0.0)
    log = tmp_path / "selection.jsonl"
    with pytest.raises(SelectionError) as info:
        select_part([sel], SUNFLOWER, "enjoy it", VOCAB, None, log, attempts=2)
    assert len(server.requests) == 3
    assert server.requests[0]["headers"]["Authorization"] == f"Bearer {SECRET}"  # it was sent...
    text = log.read_text()
    for where in (text, str(info.value)):  # ...but never written down, in any letter case
        assert SECRET.lower() not in where.lower()
    assert "***" in text


def test_all_selectors_failing_raises_with_every_reason(registry, server, tmp_path):
    server.script = [Reply("blade"), Reply("blade")]
    sel = make_openai(registry, server)
    expert = registry.create("part_selector", "expert", {})
    log = tmp_path / "selection.jsonl"
    with pytest.raises(SelectionError) as info:
        select_part([("openai", sel), ("expert", expert)], "a garden gnome", "paint it", ["hat", "beard"], None, log)
    msg = str(info.value)
    assert "openai (attempt 1)" in msg and "openai (attempt 2)" in msg and "expert (attempt 1)" in msg
    assert str(log) in msg
    assert read_log(log)[-1]["event"] == "failed"


def test_empty_chain_is_an_error():
    with pytest.raises(SelectionError, match="no part selectors"):
        select_part([], SUNFLOWER, "enjoy it")
