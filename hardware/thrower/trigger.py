"""Thrower trigger over TCP, one JSON object per line each way.

``{"cmd": "arm", "seed": s, "thrower": name, "trial": n, "release_pos": [..], "release_vel": [..],
"spin": [..]}`` loads the ledger's throw; ``{"cmd": "fire"}`` releases it. Every request is answered with
``{"ok": true, ...}`` or ``{"ok": false, "error": "..."}`` within ``thrower.ack_timeout_s``.

The trigger is interlocked: :meth:`ThrowerTrigger.fire` takes the arm's readiness check and
refuses (:class:`InterlockError`) unless it returns no reason, so nothing is thrown at an arm
that is not at home, at rest, with motors on and EGM running.
"""

from __future__ import annotations

import json
import socket
import time
from typing import Callable

from harness.protocols import ThrowSpec

from hardware.config import ThrowerLinkConfig
from hardware.netcheck import HardwareConfigError, connect_tcp


class InterlockError(RuntimeError):
    """The thrower was not fired: the arm is not ready (the reason says why)."""


class ThrowerError(RuntimeError):
    """The thrower did not acknowledge (timeout, refusal, lost link). ``code`` names the fault."""

    def __init__(self, code: str, message: str):
        super().__init__(f"{code}: {message}")
        self.code = code


class ThrowerTrigger:
    def __init__(self, cfg: ThrowerLinkConfig):
        self.cfg = cfg
        self._sock: socket.socket | None = None
        self._rx = b""
        self.last_ack_s: float | None = None  # fire -> ack round trip of the last throw
        self.last_fired_ns: int | None = None  # thrower's stamp of the release command

    def open(self) -> None:
        self._sock = connect_tcp("thrower", self.cfg.host, self.cfg.port, self.cfg.ack_timeout_s)

    def close(self) -> None:
        if self._sock is not None:
            self._sock.close()
            self._sock = None

    def _request(self, msg: dict) -> dict:
        if self._sock is None:
            try:
                self.open()
            except HardwareConfigError as exc:
                raise ThrowerError("thrower_lost", str(exc)) from None
        deadline = time.monotonic() + self.cfg.ack_timeout_s
        try:
            self._sock.sendall((json.dumps(msg) + "\n").encode())
            while b"\n" not in self._rx:
                left = deadline - time.monotonic()
                if left <= 0:
                    raise ThrowerError("thrower_timeout", f"no answer to {msg['cmd']!r} within {self.cfg.ack_timeout_s} s")
                self._sock.settimeout(left)
                chunk = self._sock.recv(4096)
                if not chunk:
                    raise ThrowerError("thrower_lost", "the thrower closed the connection")
                self._rx += chunk
        except (socket.timeout, TimeoutError):
            self.close()
            raise ThrowerError("thrower_timeout", f"no answer to {msg['cmd']!r} within {self.cfg.ack_timeout_s} s") from None
        except OSError as exc:
            self.close()
            raise ThrowerError("thrower_lost", f"{exc}") from None
        except ThrowerError:
            self.close()
            raise
        line, _, self._rx = self._rx.partition(b"\n")
        try:
            reply = json.loads(line)
        except ValueError:
            raise ThrowerError("thrower_protocol", f"unparsable answer {line[:80]!r}") from None
        if not reply.get("ok"):
            raise ThrowerError("thrower_refused", str(reply.get("error", reply)))
        return reply

    def arm(self, throw: ThrowSpec) -> None:
        # seed and thrower name the ledger row (a real thrower ignores them; the emulated world
        # draws the trial's ball from them, as the simulator does)
        self._request({"cmd": "arm", "seed": throw.seed, "thrower": throw.thrower, "trial": throw.trial,
                       "release_pos": list(throw.release_pos), "release_vel": list(throw.release_vel),
                       "spin": list(throw.spin)})

    def fire(self, not_ready: Callable[[], str | None]) -> float:
        """Fire if ``not_ready()`` returns None; returns the ack round trip (s)."""
        reason = not_ready()
        if reason is not None:
            raise InterlockError(f"thrower not fired: {reason}")
        t0 = time.monotonic()
        reply = self._request({"cmd": "fire"})
        self.last_ack_s = time.monotonic() - t0
        self.last_fired_ns = reply.get("fired_ns")
        return self.last_ack_s
