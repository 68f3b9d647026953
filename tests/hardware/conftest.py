"""Fixtures for the hardware-plugin tests that need no hardware (fake RTDE server, recordings)."""

from __future__ import annotations

import random
import subprocess
import sys
import time
from pathlib import Path

import pytest

HERE = Path(__file__).parent
sys.path.insert(0, str(HERE))


class FakeRtde:
    """Handle on a running fake_rtde_server.py process."""

    def __init__(self, host: str, proc: subprocess.Popen) -> None:
        self.host = host
        self.proc = proc

    def send(self, line: str) -> None:
        assert self.proc.stdin is not None
        self.proc.stdin.write(line + "\n")
        self.proc.stdin.flush()
        assert self.proc.stdout is not None
        reply = self.proc.stdout.readline().strip()
        while reply == "client":  # connection notices interleave with command replies
            reply = self.proc.stdout.readline().strip()
        assert reply == "ok", reply

    def close(self) -> None:
        if self.proc.poll() is None:
            try:
                assert self.proc.stdin is not None
                self.proc.stdin.write("quit\n")
                self.proc.stdin.flush()
                self.proc.wait(timeout=3)
            except (OSError, subprocess.TimeoutExpired):
                self.proc.kill()
                self.proc.wait(timeout=3)
        for pipe in (self.proc.stdin, self.proc.stdout):
            if pipe is not None and not pipe.closed:
                pipe.close()


@pytest.fixture
def fake_rtde():
    """A fake UR controller on a random loopback address, port 30004 (ur_rtde's fixed port)."""
    pytest.importorskip("rtde_receive")
    for _ in range(5):
        host = f"127.{random.randint(1, 254)}.{random.randint(0, 254)}.{random.randint(1, 254)}"
        proc = subprocess.Popen([sys.executable, str(HERE / "fake_rtde_server.py"), host], stdin=subprocess.PIPE,
                                stdout=subprocess.PIPE, text=True)
        assert proc.stdout is not None
        line = proc.stdout.readline().strip()
        if line == "listening":
            server = FakeRtde(host, proc)
            try:
                yield server
            finally:
                server.close()
            return
        proc.kill()
        proc.wait(timeout=3)
        proc.stdin.close()
        proc.stdout.close()
        time.sleep(0.1)
    pytest.skip("could not bind a fake RTDE server on a loopback address")
