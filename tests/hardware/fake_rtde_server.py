"""A small fake UR controller speaking the RTDE wire protocol (output side only), for tests.

Run as a separate process (the real ur_rtde client holds the GIL while it connects, so a server
thread in the test process would never answer): ``python fake_rtde_server.py HOST [PORT]``.
It answers REQUEST_PROTOCOL_VERSION ('V'), GET_URCONTROL_VERSION ('v'),
CONTROL_PACKAGE_SETUP_OUTPUTS ('O'), START ('S') and PAUSE ('P'), then streams DATA_PACKAGE ('U')
messages with the requested outputs at 125 Hz. Every message is ``uint16 size, uint8 type,
payload``, big-endian, as in Universal Robots' RTDE guide.

Commands on stdin, one per line (state changes apply to the next packets):
  ``q a b c d e f``          actual_q (radians)
  ``pose x y z rx ry rz``    actual_TCP_pose
  ``safety_mode N``          ``safety_status_bits N``   ``robot_mode N``
  ``freeze``                 keep the socket open but stop sending packets (a hung link)
  ``drop``                   close the client connection (a pulled cable)
  ``quit``                   exit
It prints ``listening`` once bound and ``client`` when a client started streaming, and exits on
its own after 120 s (a bounded loop, so a failed test cannot leave it running).
"""

from __future__ import annotations

import select
import socket
import struct
import sys
import threading
import time

TYPES = {
    "timestamp": "DOUBLE", "actual_q": "VECTOR6D", "actual_TCP_pose": "VECTOR6D", "target_q": "VECTOR6D",
    "actual_qd": "VECTOR6D", "target_TCP_pose": "VECTOR6D", "robot_mode": "INT32", "safety_mode": "INT32",
    "safety_status_bits": "UINT32", "robot_status_bits": "UINT32", "runtime_state": "UINT32",
    "speed_scaling": "DOUBLE",
}
FMT = {"DOUBLE": ">d", "VECTOR6D": ">6d", "INT32": ">i", "UINT32": ">I"}
LIFETIME_S = 120.0


class State:
    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.values = {"actual_q": [0.0, -1.57, 1.57, -1.57, -1.57, 0.0], "actual_TCP_pose": [0.3, 0.1, 0.3, 0.0, 3.14, 0.0],
                       "target_q": [0.0] * 6, "actual_qd": [0.0] * 6, "target_TCP_pose": [0.0] * 6, "robot_mode": 7,
                       "safety_mode": 1, "safety_status_bits": 1, "robot_status_bits": 3, "runtime_state": 1,
                       "speed_scaling": 1.0}
        self.freeze = False
        self.drop = False
        self.quit = False


def _msg(kind: str, payload: bytes = b"") -> bytes:
    return struct.pack(">HB", 3 + len(payload), ord(kind)) + payload


def _read(conn: socket.socket, n: int) -> bytes:
    buf = b""
    while len(buf) < n:
        chunk = conn.recv(n - len(buf))
        if not chunk:
            raise ConnectionError("client closed")
        buf += chunk
    return buf


def serve(conn: socket.socket, st: State, t_end: float) -> None:
    names: list[str] = []
    streaming = False
    t0 = time.monotonic()
    next_send = time.monotonic()
    while time.monotonic() < t_end and not st.quit:
        if st.drop:
            st.drop = False
            return
        timeout = max(0.0, next_send - time.monotonic()) if streaming else 0.05
        readable, _, _ = select.select([conn], [], [], timeout)
        if readable:
            size, kind = struct.unpack(">HB", _read(conn, 3))
            body = _read(conn, size - 3) if size > 3 else b""
            if kind == ord("V"):
                conn.sendall(_msg("V", b"\x01"))
            elif kind == ord("v"):
                conn.sendall(_msg("v", struct.pack(">IIII", 5, 11, 0, 0)))
            elif kind == ord("O"):
                names = [n for n in body[8:].decode().split(",") if n]
                types = ",".join(TYPES.get(n, "NOT_FOUND") for n in names)
                conn.sendall(_msg("O", b"\x01" + types.encode()))
            elif kind == ord("S"):
                conn.sendall(_msg("S", b"\x01"))
                streaming = True
                print("client", flush=True)
            elif kind == ord("P"):
                conn.sendall(_msg("P", b"\x01"))
                streaming = False
            continue
        if streaming and not st.freeze and time.monotonic() >= next_send:
            with st.lock:
                payload = b"\x01"
                for n in names:
                    t = TYPES.get(n)
                    if n == "timestamp":
                        payload += struct.pack(">d", time.monotonic() - t0)
                    elif t is not None:
                        v = st.values[n]
                        payload += struct.pack(FMT[t], *(v if isinstance(v, list) else [v]))
            conn.sendall(_msg("U", payload))
            next_send += 1 / 125
        elif streaming and st.freeze:
            next_send = time.monotonic() + 1 / 125


def commands(st: State) -> None:
    for line in sys.stdin:
        parts = line.split()
        if not parts:
            continue
        cmd, args = parts[0], parts[1:]
        with st.lock:
            if cmd == "q":
                st.values["actual_q"] = [float(a) for a in args]
            elif cmd == "pose":
                st.values["actual_TCP_pose"] = [float(a) for a in args]
            elif cmd in ("safety_mode", "safety_status_bits", "robot_mode"):
                st.values[cmd] = int(args[0])
            elif cmd == "freeze":
                st.freeze = True
            elif cmd == "drop":
                st.drop = True
            elif cmd == "quit":
                st.quit = True
                return
        print("ok", flush=True)
    st.quit = True


def main() -> None:
    host = sys.argv[1]
    port = int(sys.argv[2]) if len(sys.argv) > 2 else 30004
    st = State()
    t_end = time.monotonic() + LIFETIME_S
    srv = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    srv.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    srv.bind((host, port))
    srv.listen(2)
    srv.settimeout(0.2)
    print("listening", flush=True)
    threading.Thread(target=commands, args=(st,), daemon=True).start()
    while time.monotonic() < t_end and not st.quit:
        try:
            conn, _ = srv.accept()
        except TimeoutError:
            continue
        conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        try:
            serve(conn, st, t_end)
        except (ConnectionError, OSError):
            pass
        finally:
            conn.close()
    srv.close()


if __name__ == "__main__":
    main()
