"""Part selector backed by any OpenAI-compatible ``/v1/chat/completions`` endpoint.

Works with OpenAI, Ollama, vLLM, LM Studio and anything speaking the same protocol. Standard
library only (urllib). The API key is read from the environment variable named by
``api_key_env`` at request time, checked (printable ASCII, no whitespace) before it is used, and
never appears in a config, a log or an error message. Redirects are refused (the key goes only to
``base_url``'s origin) and ``timeout_s`` is a deadline for the whole request (:mod:`._http`).
"""

from __future__ import annotations

import http.client
import ipaddress
import json
import os
import re
import time
import urllib.error
import urllib.parse
import urllib.request
from collections.abc import Sequence
from typing import Any

from gautoao_core.errors import SelectionError
from gautoao_core.interfaces import PartSelector
from gautoao_core.types import PartAnswer

from . import OpenAIOptions
from ._http import build_opener

#: How ``{vocabulary}`` is filled when the object's part names are known.
VOCABULARY_TEMPLATE = " Choose one of: {parts}."
_RETRY_STATUS = {408, 409, 425, 429, 500, 502, 503, 504}
_MAX_BODY = 1 << 20  # refuse to read more than 1 MiB of response


class OpenAISelector(PartSelector):
    """Asks a chat model for the part. Transport failures are retried here; answer validation
    and the fallback chain live in :func:`gautoao_core.selection.select_part`."""

    deterministic = False
    accepts_feedback = True

    def __init__(self, options: OpenAIOptions, label: str = "openai") -> None:
        self.options = options
        self.label = label
        self.last_exchange: dict[str, Any] | None = None
        base = options.base_url.rstrip("/")
        self.url = base if base.endswith("/chat/completions") else base + "/chat/completions"
        host = urllib.parse.urlsplit(self.url).hostname or ""
        # No proxy for loopback servers (Ollama, vLLM, tests), whatever http_proxy says.
        self._opener = build_opener(use_env_proxies=not _is_loopback(host))

    # -- prompt ----------------------------------------------------------------------------
    def build_messages(self, object_phrase: str, task: str, vocabulary: Sequence[str] | None = None,
                       feedback: str | None = None) -> list[dict[str, str]]:
        vocab = VOCABULARY_TEMPLATE.format(parts=", ".join(vocabulary)) if vocabulary else ""
        user = self.options.prompt_template.format(object=object_phrase.strip(), task=task.strip(), vocabulary=vocab)
        messages = []
        if self.options.system_prompt:
            messages.append({"role": "system", "content": self.options.system_prompt})
        messages.append({"role": "user", "content": user})
        if feedback:
            messages.append({"role": "user", "content": feedback})
        return messages

    # -- secrets ---------------------------------------------------------------------------
    def _api_key(self) -> str | None:
        env = (self.options.api_key_env or "").strip()
        if not env:
            return None
        key = os.environ.get(env, "").strip()
        if not key:
            raise SelectionError(
                f"openai part selector: the environment variable {env} (named by api_key_env) is not set or empty; "
                f"export {env}=<your key>, or set api_key_env: null for a local server that needs no key")
        bad = next((i for i, ch in enumerate(key) if not "!" <= ch <= "~"), None)
        if bad is not None:  # it would break (or inject into) the header; the message never shows it
            kind = "not ASCII" if ord(key[bad]) > 127 else "whitespace or a control character"
            raise SelectionError(
                f"openai part selector: the value of {env} is not a usable API key: character {bad + 1} is {kind} "
                f"(an API key is printable ASCII without spaces); export {env} again with the key alone")
        return key

    def redact(self, text: str) -> str:
        """``text`` with the current API key (if any) replaced by ``***``: as it is, as JSON and
        ``repr`` quote it, and each of its runs between whitespace/control characters."""
        env = (self.options.api_key_env or "").strip()
        key = os.environ.get(env, "").strip() if env else ""
        for variant in _key_variants(key):
            # Case-insensitive: answer validation lower-cases text, and a lower-cased key is still a leak.
            text = re.sub(re.escape(variant), "***", text, flags=re.IGNORECASE)
        return text

    # -- request ---------------------------------------------------------------------------
    def select(self, object_phrase: str, task: str, vocabulary: Sequence[str] | None = None,
               feedback: str | None = None) -> PartAnswer:
        o = self.options
        messages = self.build_messages(object_phrase, task, vocabulary, feedback)
        self.last_exchange = {"url": self.url, "model": o.model,
                              "prompt": "\n\n".join(m["content"] for m in messages), "transport": []}
        key = self._api_key()
        body = json.dumps({"model": o.model, "messages": messages, "temperature": o.temperature,
                           "max_tokens": o.max_tokens, "n": 1, "stream": False}).encode()
        headers = {"Content-Type": "application/json", "Accept": "application/json"}
        if key:
            headers["Authorization"] = f"Bearer {key}"
        transport: list[dict[str, Any]] = self.last_exchange["transport"]
        last_problem = ""
        for attempt in range(o.retries + 1):  # bounded: retries + 1 requests at most
            t0 = time.perf_counter()
            wait: float | None = None
            try:
                req = urllib.request.Request(self.url, data=body, headers=headers, method="POST")
                with self._opener.open(req, timeout=o.timeout_s) as resp:
                    status = resp.status
                    payload = resp.read(_MAX_BODY + 1)
                transport.append({"attempt": attempt + 1, "status": status, "seconds": _dt(t0)})
                return self._parse(payload, o.model)
            except urllib.error.HTTPError as exc:
                detail = _error_detail(exc)
                if 300 <= exc.code < 400:
                    detail = f"redirect to {(exc.headers.get('Location') if exc.headers else None) or '(no Location)'}"[:300]
                transport.append({"attempt": attempt + 1, "status": exc.code, "seconds": _dt(t0),
                                  "error": self.redact(detail)})
                last_problem = f"HTTP {exc.code} {exc.reason}: {detail}"
                if exc.code not in _RETRY_STATUS:
                    raise SelectionError(self.redact(self._hint(exc.code, last_problem))) from None
                wait = _retry_after(exc.headers.get("Retry-After") if exc.headers else None)
            except TimeoutError as exc:
                transport.append({"attempt": attempt + 1, "error": f"timeout after {o.timeout_s:g} s", "seconds": _dt(t0)})
                last_problem = f"no answer within timeout_s={o.timeout_s:g} s ({exc or 'timed out'})"
            except urllib.error.URLError as exc:
                reason = exc.reason
                timed_out = isinstance(reason, TimeoutError)
                msg = f"timeout after {o.timeout_s:g} s" if timed_out else f"connection failed: {reason}"
                transport.append({"attempt": attempt + 1, "error": self.redact(msg), "seconds": _dt(t0)})
                last_problem = msg
            except (http.client.HTTPException, OSError) as exc:  # ConnectionError, a shut TLS stream, ...
                transport.append({"attempt": attempt + 1, "error": self.redact(f"{type(exc).__name__}: {exc}"),
                                  "seconds": _dt(t0)})
                last_problem = f"connection broke: {type(exc).__name__}: {exc}"
            except SelectionError:
                raise
            except Exception as exc:  # e.g. http.client refusing a header: its text may quote the key
                raise SelectionError(self.redact(
                    f"openai part selector: the request to {self.url} failed: {type(exc).__name__}: {exc}")) from None
            if attempt < o.retries:
                delay = min(o.max_backoff_s, o.backoff_s * (2 ** attempt))
                if wait is not None:
                    delay = min(o.max_backoff_s, max(delay, wait))
                time.sleep(delay)
        raise SelectionError(self.redact(
            f"openai part selector: {self.url} (model {o.model}) failed after {o.retries + 1} attempt(s): "
            f"{last_problem}; check that the server is running and reachable, or raise timeout_s/retries"))

    def _parse(self, payload: bytes, model: str) -> PartAnswer:
        if len(payload) > _MAX_BODY:
            raise SelectionError(f"openai part selector: response from {self.url} is larger than 1 MiB; not a chat completion")
        try:
            data = json.loads(payload.decode("utf-8"))
            content = data["choices"][0]["message"]["content"]
        except (UnicodeDecodeError, json.JSONDecodeError, KeyError, IndexError, TypeError) as exc:
            excerpt = self.redact(payload[:200].decode("utf-8", "replace"))
            raise SelectionError(
                f"openai part selector: {self.url} did not return a chat completion "
                f"({type(exc).__name__}; body starts {excerpt!r}); is base_url an OpenAI-compatible /v1 endpoint?") from None
        text = "" if content is None else str(content)
        self.last_exchange = {**(self.last_exchange or {}), "raw": self.redact(text)}
        return PartAnswer(part=text.strip(), raw=text, source=f"{self.label}:{model}")

    def _hint(self, code: int, problem: str) -> str:
        env = self.options.api_key_env
        if 300 <= code < 400:
            return (f"openai part selector: {problem}; {self.url} answered with a redirect, and redirects are never "
                    "followed (the API key goes only to base_url's origin): set base_url to the final address")
        hints = {
            401: f"the server refused the API key; check the key in ${env}" if env else
                 "the server wants an API key; set api_key_env to the variable that holds it",
            403: "the key is not allowed to use this model",
            404: f"no such endpoint or model; check base_url ({self.options.base_url}) and model ({self.options.model})",
            400: "the server rejected the request; check model and max_tokens",
        }
        return f"openai part selector: {problem}; {hints.get(code, 'see the server log')}"


def _key_variants(key: str) -> list[str]:
    """The forms in which a key can show up in a log line or a message, longest first."""
    if len(key) < 4:
        return []
    forms = {key, json.dumps(key)[1:-1], repr(key)[1:-1], repr(key.encode("utf-8", "replace"))[2:-1]}
    forms |= {run for run in re.split(r"[\s\x00-\x1f\x7f]+", key) if len(run) >= 6}
    return sorted(forms, key=len, reverse=True)


def _dt(t0: float) -> float:
    return round(time.perf_counter() - t0, 4)


def _error_detail(exc: urllib.error.HTTPError) -> str:
    try:
        raw = exc.read(2000).decode("utf-8", "replace")
    except Exception:  # the body is only for the message; a broken one must not hide the status
        raw = ""
    finally:
        exc.close()
    try:
        err = json.loads(raw).get("error")
        if isinstance(err, dict):
            raw = str(err.get("message", raw))
        elif isinstance(err, str):
            raw = err
    except (json.JSONDecodeError, AttributeError):
        pass
    return " ".join(raw.split())[:300]


def _retry_after(value: str | None) -> float | None:
    if not value:
        return None
    try:
        return max(0.0, float(value))
    except ValueError:
        return None  # HTTP-date form: fall back to our own backoff


def _is_loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def make_openai(options: OpenAIOptions) -> OpenAISelector:
    return OpenAISelector(options)
