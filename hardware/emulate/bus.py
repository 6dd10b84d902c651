"""The emulators' private loopback bus: one JSON object per UDP datagram, and process plumbing."""

from __future__ import annotations

import json
import os
import select
import signal
import socket
import sys
import time

from hardware.rt import realtime


def udp_socket(port: int = 0, host: str = "127.0.0.1") -> socket.socket:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind((host, port))
    s.setblocking(False)
    return s


def send(sock: socket.socket, addr, msg: dict) -> None:
    try:
        sock.sendto(json.dumps(msg, separators=(",", ":")).encode(), tuple(addr))
    except OSError:
        pass  # a peer that is gone (ECONNREFUSED on loopback): the bus is best effort


def drain(sock: socket.socket) -> list[tuple[bytes, tuple]]:
    out = []
    while True:
        try:
            out.append(sock.recvfrom(65536))
        except (BlockingIOError, InterruptedError):
            return out
        except OSError:
            continue  # ICMP port unreachable from an earlier send


def drain_json(sock: socket.socket) -> list[tuple[dict, tuple]]:
    out = []
    for data, addr in drain(sock):
        try:
            out.append((json.loads(data), addr))
        except ValueError:
            pass
    return out


def wait_readable(socks, timeout_s: float) -> list:
    if timeout_s <= 0:
        timeout_s = 0
    try:
        r, _, _ = select.select(socks, [], [], timeout_s)
        return r
    except (OSError, ValueError):
        return []


class Lifetime:
    """Bounded life of an emulator process: SIGTERM, ``max_s``, or its parent's death end it."""

    def __init__(self, max_s: float, parent_pid: int | None, rt_priority: int = 10):
        realtime(rt_priority)  # emulated devices keep their cadence on a loaded machine
        self.deadline = time.monotonic() + max_s
        self.parent_pid = parent_pid
        self.stopping = False
        signal.signal(signal.SIGTERM, self._stop)
        signal.signal(signal.SIGINT, self._stop)
        self._next_parent_check = 0.0

    def _stop(self, *_):
        self.stopping = True

    def alive(self) -> bool:
        now = time.monotonic()
        if self.stopping or now > self.deadline:
            return False
        if self.parent_pid is not None and now > self._next_parent_check:
            self._next_parent_check = now + 0.5
            if os.getppid() != self.parent_pid:
                return False
        return True


def announce(**ports) -> None:
    """Tell the launcher we are ready and where: one ``READY {json}`` line on stdout."""
    sys.stdout.write("READY " + json.dumps(ports) + "\n")
    sys.stdout.flush()
