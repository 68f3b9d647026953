"""A scripted OpenAI-compatible chat-completions server on 127.0.0.1 for the selector tests.

Each POST takes the next :class:`Reply` of the script (an exhausted script answers HTTP 500 so a
test that asks too often fails loudly). Requests are recorded (path, headers, JSON body). Slow
and dripping replies wait on an event, so stopping the server releases them at once.
"""

from __future__ import annotations

import json
import threading
from dataclasses import dataclass, field
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from typing import Any


@dataclass
class Reply:
    content: str | None = "stems"
    status: int = 200
    delay_s: float = 0.0
    headers: dict[str, str] = field(default_factory=dict)
    #: Raw body instead of a chat completion; "{auth}" is replaced by the Authorization header received.
    body: str | None = None
    #: > 0: send the whole response (status line, headers, body) one byte per drip_s seconds.
    drip_s: float = 0.0


class FakeChatServer:
    def __init__(self) -> None:
        self.script: list[Reply] = []
        self.requests: list[dict[str, Any]] = []
        self._release = threading.Event()
        self._lock = threading.Lock()
        server = self

        class Handler(BaseHTTPRequestHandler):
            protocol_version = "HTTP/1.1"

            def log_message(self, *args: Any) -> None:  # keep test output clean
                pass

            def do_POST(self) -> None:
                length = int(self.headers.get("Content-Length", "0"))
                raw = self.rfile.read(length)
                auth = self.headers.get("Authorization", "")
                with server._lock:
                    server.requests.append({"path": self.path, "headers": dict(self.headers),
                                            "json": json.loads(raw or b"{}")})
                    reply = server.script.pop(0) if server.script else Reply(status=500, body='{"error": "script exhausted"}')
                if reply.delay_s:
                    server._release.wait(reply.delay_s)
                if reply.body is not None:
                    payload = reply.body.replace("{auth}", auth).encode()
                else:
                    payload = json.dumps({
                        "id": "cmpl-test", "object": "chat.completion", "model": "test-model",
                        "choices": [{"index": 0, "finish_reason": "stop",
                                     "message": {"role": "assistant",
                                                 "content": None if reply.content is None
                                                 else reply.content.replace("{auth}", auth)}}],
                    }).encode()
                if reply.drip_s:
                    self._drip(reply, payload)
                    return
                try:
                    self.send_response(reply.status)
                    self.send_header("Content-Type", "application/json")
                    self.send_header("Content-Length", str(len(payload)))
                    for k, v in reply.headers.items():
                        self.send_header(k, v)
                    self.end_headers()
                    self.wfile.write(payload)
                except (BrokenPipeError, ConnectionResetError):
                    pass  # the client gave up (timeout test): nothing to answer

            def _drip(self, reply: Reply, payload: bytes) -> None:
                head = f"HTTP/1.1 {reply.status} OK\r\nContent-Type: application/json\r\n" \
                       f"Content-Length: {len(payload)}\r\n\r\n".encode()
                raw = head + payload
                try:
                    for i in range(len(raw)):
                        if server._release.wait(reply.drip_s):
                            return  # the server stops
                        self.wfile.write(raw[i:i + 1])
                except (BrokenPipeError, ConnectionResetError):
                    pass  # the client gave up

        class Server(ThreadingHTTPServer):
            daemon_threads = True

            def handle_error(self, request: Any, client_address: Any) -> None:
                pass

        self.httpd = Server(("127.0.0.1", 0), Handler)
        self.thread = threading.Thread(target=self.httpd.serve_forever, kwargs={"poll_interval": 0.05}, daemon=True)

    @property
    def base_url(self) -> str:
        return f"http://127.0.0.1:{self.httpd.server_address[1]}/v1"

    def start(self) -> FakeChatServer:
        self.thread.start()
        return self

    def stop(self) -> None:
        self._release.set()
        self.httpd.shutdown()
        self.httpd.server_close()
        self.thread.join(timeout=5)


def make_openai(registry: Any, server: FakeChatServer, **options: Any) -> Any:
    """The registry's openai selector pointed at ``server`` (no key, 2 s deadline, no retries unless given)."""
    opts = {"base_url": server.base_url, "model": "test-model", "api_key_env": None,
            "timeout_s": 2.0, "retries": 0, "backoff_s": 0.0, **options}
    return registry.create("part_selector", "openai", opts)
