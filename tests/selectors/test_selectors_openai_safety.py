"""The openai selector keeps its key at home: no redirect is followed, a malformed key is refused
without being echoed, recorded errors are redacted, and a slow server cannot outlast timeout_s.
All servers listen on 127.0.0.1 (tests/selectors/fake_chat_server.py)."""

from __future__ import annotations

import json
import time

import pytest
from fake_chat_server import FakeChatServer, Reply, make_openai

from gautoao_core.errors import SelectionError
from gautoao_core.selection import select_part

SUNFLOWER = "a bouquet of sunflowers"
VOCAB = ["blossoms", "stems", "leaves"]
KEY_ENV = "GAUTOAO_TEST_LLM_KEY"
SECRET = "sk-test-SECRET-0123456789abcdef"


@pytest.fixture
def servers():
    made: list[FakeChatServer] = []

    def new() -> FakeChatServer:
        made.append(FakeChatServer().start())
        return made[-1]

    yield new
    for s in made:
        s.stop()


def _openai(registry, server, **options):
    return make_openai(registry, server, **{"api_key_env": KEY_ENV, **options})


@pytest.mark.parametrize("code, target", [(302, "other"), (307, "other"), (308, "other"), (301, "same")])
def test_redirects_are_refused_and_the_key_stays_at_its_origin(registry, servers, monkeypatch, code, target):
    monkeypatch.setenv(KEY_ENV, SECRET)
    server, other = servers(), servers()
    other.script = [Reply("stems")] * 2
    location = (other if target == "other" else server).base_url + "/chat/completions"
    server.script = [Reply(status=code, headers={"Location": location}, body="")] + [Reply("stems")] * 2
    sel = _openai(registry, server, retries=2)
    with pytest.raises(SelectionError) as info:
        sel.select(SUNFLOWER, "put it into the vase", VOCAB)
    msg = str(info.value)
    assert f"HTTP {code}" in msg and location in msg and "redirects are never followed" in msg
    assert len(server.requests) == 1  # refused, not retried, not followed
    assert other.requests == []  # the other origin never saw a request, let alone the Authorization header
    assert SECRET not in msg


@pytest.mark.parametrize("bad, kind", [
    ("sk-test-SECRET\nX-Injected: yes-0123456789", "whitespace or a control character"),
    ("sk-test-SECRET 0123456789abcdef", "whitespace or a control character"),
    ("sk-test-SECRET\x1b[2J-0123456789abcdef", "whitespace or a control character"),
    ("sk-test-SECRÉT-0123456789abcdef", "not ASCII"),
])
def test_a_malformed_key_is_refused_before_use_and_never_echoed(registry, servers, tmp_path, monkeypatch, capfd,
                                                                bad, kind):
    monkeypatch.setenv(KEY_ENV, bad)
    server = servers()
    server.script = [Reply("stems")]
    sel = _openai(registry, server)
    log = tmp_path / "results" / "selection_log.jsonl"
    with pytest.raises(SelectionError) as info:
        select_part([sel], SUNFLOWER, "put it into the vase", VOCAB, None, log)
    assert server.requests == []  # nothing was sent
    msg = str(info.value)
    assert KEY_ENV in msg and kind in msg
    out, err = capfd.readouterr()
    pieces = ["sk-test-SECRET", "0123456789", "SECRÉT", "X-Injected"]
    for where in (msg, log.read_text(), out, err, json.dumps(msg)):
        for piece in pieces:
            assert piece not in where, (piece, where)


def test_redaction_covers_the_forms_a_key_is_quoted_in(registry, servers, monkeypatch):
    key = "sk-test-SECRET\nsecond-half-0123456789"
    monkeypatch.setenv(KEY_ENV, key)
    sel = _openai(registry, servers())
    quoted = [key, json.dumps({"e": key}), repr(key), repr(f"Bearer {key}".encode()), key.upper()]
    for text in quoted:
        red = sel.redact(f"error: {text} end")
        assert "sk-test-SECRET".lower() not in red.lower() and "second-half" not in red, red
        assert red.startswith("error: ") and red.endswith(" end")


@pytest.mark.parametrize("timeout_s", [1.0, 1.5])
def test_a_dripping_server_fails_by_the_deadline(registry, servers, tmp_path, timeout_s):
    server = servers()
    server.script = [Reply("stems", drip_s=0.5)]  # one byte every half second: each read is quick
    sel = _openai(registry, server, api_key_env=None, timeout_s=timeout_s)
    expert = registry.create("part_selector", "expert", {})
    log = tmp_path / "selection_log.jsonl"
    t0 = time.perf_counter()
    ans = select_part([("openai", sel), ("expert", expert)], SUNFLOWER, "put it into the vase", VOCAB, None, log)
    elapsed = time.perf_counter() - t0
    assert ans.source == "expert"
    assert timeout_s - 0.05 < elapsed < timeout_s + 0.75, elapsed
    first = [json.loads(ln) for ln in log.read_text().splitlines()][0]
    assert first["verdict"] == "error" and "timeout" in first["reason"]


def test_a_slow_but_steady_answer_within_the_deadline_is_read(registry, servers):
    server = servers()
    server.script = [Reply("stems", drip_s=0.002)]  # about 0.5 s for the whole response
    sel = _openai(registry, server, api_key_env=None, timeout_s=10.0)
    assert sel.select(SUNFLOWER, "put it into the vase", VOCAB).part == "stems"


def test_any_failure_inside_a_request_is_a_redacted_selection_error(registry, servers, monkeypatch):
    monkeypatch.setenv(KEY_ENV, SECRET)
    server = servers()
    sel = _openai(registry, server)
    # an answer that is no chat completion keeps its own message
    server.script = [Reply(body="<html>no</html>")]
    with pytest.raises(SelectionError, match="did not return a chat completion"):
        sel.select(SUNFLOWER, "put it into the vase", VOCAB)

    # an unexpected error whose text quotes the key (as http.client's header check does)
    def broken_open(req, timeout):
        raise ValueError(f"Invalid header value {req.headers['Authorization']!r}")

    monkeypatch.setattr(sel._opener, "open", broken_open)
    with pytest.raises(SelectionError) as info:
        sel.select(SUNFLOWER, "put it into the vase", VOCAB)
    assert "ValueError: Invalid header value" in str(info.value) and SECRET not in str(info.value)
    assert info.value.__cause__ is None and info.value.__suppress_context__
