"""A fault-injecting UDP proxy for loopback tests: device -> proxy -> harness, and the replies back.

The device (an emulator) sends to ``listen`` port; the proxy forwards each datagram to
``target`` from its own upstream socket, so the harness answers the proxy, which passes the
answer back to the device's address. :attr:`FaultProxy.fault` switches the forward path
(device -> harness) at any moment:

``none`` | ``drop`` (every datagram) | ``delay`` (``delay_s`` each) | ``jitter`` (uniform
0..``delay_s``, so datagrams also reorder) | ``reorder`` (adjacent pairs swapped) |
``duplicate`` (each sent twice) | ``truncate`` (the first half only) | ``garbage`` (random
bytes of the same length) | ``wrong_source`` (sent from 127.0.0.2) | ``kill`` (the proxy stops
both directions: a dead peer).

Bounded: the thread stops on :meth:`close` or after ``max_s``.
"""

from __future__ import annotations

import heapq
import select
import socket
import threading
import time

import numpy as np

FAULTS = ("none", "drop", "delay", "jitter", "reorder", "duplicate", "truncate", "garbage", "wrong_source", "kill")


class FaultProxy:
    def __init__(self, target: tuple[str, int], delay_s: float = 0.03, seed: int = 0, max_s: float = 600.0):
        self.target = tuple(target)
        self.delay_s = delay_s
        self.rng = np.random.default_rng(seed)
        self.fault = "none"
        self.fault_since_ns: int | None = None
        self.listen = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.listen.bind(("127.0.0.1", 0))
        self.upstream = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.upstream.bind(("127.0.0.1", 0))
        self.spoof = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.spoof.bind(("127.0.0.2", 0))
        self.device_addr = None
        self.forwarded = 0
        self._held: bytes | None = None
        self._delayed: list[tuple[float, int, bytes]] = []
        self._n = 0
        self._deadline = time.monotonic() + max_s
        self._running = True
        self._thread = threading.Thread(target=self._run, name="fault-proxy", daemon=True)
        self._thread.start()

    @property
    def port(self) -> int:
        return self.listen.getsockname()[1]

    def set_fault(self, fault: str) -> None:
        if fault not in FAULTS:
            raise ValueError(f"fault must be one of {list(FAULTS)}, got {fault!r}")
        self.fault = fault
        self.fault_since_ns = time.monotonic_ns()

    def close(self) -> None:
        self._running = False
        self._thread.join(timeout=1.0)
        for s in (self.listen, self.upstream, self.spoof):
            s.close()

    def _forward(self, data: bytes) -> None:
        f = self.fault
        try:
            if f == "none":
                self.upstream.sendto(data, self.target)
            elif f == "drop" or f == "kill":
                return
            elif f in ("delay", "jitter"):
                d = self.delay_s if f == "delay" else float(self.rng.uniform(0.0, self.delay_s))
                self._n += 1
                heapq.heappush(self._delayed, (time.monotonic() + d, self._n, data))
                return
            elif f == "reorder":
                if self._held is None:
                    self._held = data
                    return
                self.upstream.sendto(data, self.target)
                self.upstream.sendto(self._held, self.target)
                self._held = None
            elif f == "duplicate":
                self.upstream.sendto(data, self.target)
                self.upstream.sendto(data, self.target)
            elif f == "truncate":
                self.upstream.sendto(data[: max(1, len(data) // 2)], self.target)
            elif f == "garbage":
                self.upstream.sendto(self.rng.integers(0, 256, len(data), dtype=np.uint8).tobytes(), self.target)
            elif f == "wrong_source":
                self.spoof.sendto(data, self.target)
            self.forwarded += 1
        except OSError:
            pass

    def _run(self) -> None:
        while self._running and time.monotonic() < self._deadline:
            timeout = 0.002 if self._delayed else 0.02
            try:
                readable, _, _ = select.select([self.listen, self.upstream], [], [], timeout)
            except (OSError, ValueError):
                return
            for s in readable:
                try:
                    data, addr = s.recvfrom(65536)
                except OSError:
                    continue
                if s is self.listen:
                    self.device_addr = addr
                    self._forward(data)
                elif self.fault != "kill" and self.device_addr is not None:
                    try:
                        self.listen.sendto(data, self.device_addr)
                    except OSError:
                        pass
            now = time.monotonic()
            while self._delayed and self._delayed[0][0] <= now:
                _, _, data = heapq.heappop(self._delayed)
                try:
                    self.upstream.sendto(data, self.target)
                except OSError:
                    pass
