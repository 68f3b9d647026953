"""The selector's HTTP opener: no redirects, and one deadline for the whole request.

* Redirects are never followed. urllib would re-send every header, ``Authorization`` included,
  to whatever host a ``Location`` names; here a 30x reaches the caller as an ``HTTPError`` and the
  selector refuses it, so the API key only ever goes to the configured origin.
* ``timeout`` (``opener.open(req, timeout=T)``) is a deadline for the whole request: connecting,
  sending, the status line, the headers and the body. A socket timeout alone bounds each read, so
  a server that drips a byte every half second would hold a query forever. Every send and receive
  gets the time left until the deadline as its socket timeout, and none starts after it. (Name
  resolution happens in the OS resolver, before the first socket exists, and is not covered.)
"""

from __future__ import annotations

import http.client
import io
import time
import urllib.request
from typing import Any


class DeadlineSocket:
    """The part of a socket that http.client uses, each send and receive bounded by ``deadline``."""

    def __init__(self, sock: Any, deadline: float) -> None:
        self._sock, self._deadline = sock, deadline
        self._readers, self._closed = 0, False

    def _arm(self) -> None:
        left = self._deadline - time.monotonic()
        if left <= 0:
            raise TimeoutError("the request deadline passed")
        self._sock.settimeout(left)

    def sendall(self, data: Any) -> None:
        self._arm()
        self._sock.sendall(data)

    def recv_into(self, buffer: Any) -> int:
        self._arm()
        return self._sock.recv_into(buffer)

    def makefile(self, mode: str = "rb", *args: Any, **kwargs: Any) -> io.BufferedReader:
        if mode != "rb":
            raise ValueError(f"only 'rb' is supported, got {mode!r}")
        self._readers += 1
        return io.BufferedReader(_Reader(self))

    def close(self) -> None:
        # urllib closes the connection's socket while the response still reads from it: the real
        # socket closes once the last reader is done, as socket.socket's own makefile does.
        self._closed = True
        if self._readers == 0:
            self._sock.close()

    def _reader_closed(self) -> None:
        self._readers -= 1
        if self._closed and self._readers == 0:
            self._sock.close()

    def __getattr__(self, name: str) -> Any:  # setsockopt, fileno, ...
        return getattr(self._sock, name)


class _Reader(io.RawIOBase):
    def __init__(self, owner: DeadlineSocket) -> None:
        self._owner = owner

    def readable(self) -> bool:
        return True

    def readinto(self, buffer: Any) -> int:
        return self._owner.recv_into(buffer)

    def close(self) -> None:
        if not self.closed:
            super().close()
            self._owner._reader_closed()


def _deadline_connection(base: type[http.client.HTTPConnection], deadline: float) -> Any:
    class Connection(base):  # type: ignore[valid-type, misc]
        def connect(self) -> None:
            self.timeout = max(1e-3, deadline - time.monotonic())  # connecting (and TLS) gets the time left
            super().connect()
            self.sock = DeadlineSocket(self.sock, deadline)  # type: ignore[has-type]

    return Connection


class _DeadlineHTTPHandler(urllib.request.HTTPHandler):
    def http_open(self, req: urllib.request.Request) -> Any:
        return self.do_open(_deadline_connection(http.client.HTTPConnection, _deadline(req)), req)


class _DeadlineHTTPSHandler(urllib.request.HTTPSHandler):
    def https_open(self, req: urllib.request.Request) -> Any:
        return self.do_open(_deadline_connection(http.client.HTTPSConnection, _deadline(req)), req,
                            context=getattr(self, "_context", None))


class _RefuseRedirects(urllib.request.HTTPRedirectHandler):
    def redirect_request(self, req: Any, fp: Any, code: int, msg: str, headers: Any, newurl: str) -> None:
        return None  # urllib then raises the 30x response as an HTTPError


def _deadline(req: urllib.request.Request) -> float:
    timeout = getattr(req, "timeout", None)
    if not isinstance(timeout, (int, float)):
        raise ValueError("the selector's opener needs opener.open(req, timeout=seconds)")
    return time.monotonic() + float(timeout)


def build_opener(*, use_env_proxies: bool) -> urllib.request.OpenerDirector:
    """An opener that refuses redirects and treats ``timeout`` as a whole-request deadline.

    ``use_env_proxies`` False: ignore http(s)_proxy (loopback servers are reached directly)."""
    handlers: list[Any] = [_RefuseRedirects(), _DeadlineHTTPHandler(), _DeadlineHTTPSHandler()]
    if not use_env_proxies:
        handlers.append(urllib.request.ProxyHandler({}))
    return urllib.request.build_opener(*handlers)
