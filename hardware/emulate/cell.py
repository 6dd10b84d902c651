"""Start, query and stop the emulator processes of one cell on loopback."""

from __future__ import annotations

import dataclasses
import json
import os
import select
import socket
import subprocess
import sys
import time
from dataclasses import dataclass

import numpy as np

from harness.ball import BallParams

from hardware.config import EmulatorConfig


class EmulatorError(RuntimeError):
    pass


@dataclass
class EmulatorProcess:
    device: str
    proc: subprocess.Popen
    ports: dict

    def alive(self) -> bool:
        return self.proc.poll() is None

    def kill(self) -> None:
        if self.alive():
            self.proc.kill()
        self.proc.wait(timeout=5)

    def stop(self) -> None:
        if self.alive():
            self.proc.terminate()
            try:
                self.proc.wait(timeout=2)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(timeout=5)
        for f in (self.proc.stdout, self.proc.stderr):
            if f is not None:
                f.close()


def spawn(device: str, cfg: dict, max_s: float) -> subprocess.Popen:
    cfg = dict(cfg, max_s=max_s, parent_pid=os.getpid())
    env = dict(os.environ)
    env.setdefault("PYTHONUNBUFFERED", "1")
    return subprocess.Popen([sys.executable, "-m", "hardware.emulate", device, json.dumps(cfg)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env)


def await_ready(device: str, proc: subprocess.Popen, timeout_s: float = 30.0) -> EmulatorProcess:
    deadline = time.monotonic() + timeout_s
    buf = b""
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            err = proc.stderr.read().decode(errors="replace")[-2000:]
            raise EmulatorError(f"emulator {device!r} exited with {proc.returncode}: {err}")
        r, _, _ = select.select([proc.stdout], [], [], 0.05)
        if r:
            chunk = os.read(proc.stdout.fileno(), 4096)
            buf += chunk
            for line in buf.split(b"\n"):
                if line.startswith(b"READY "):
                    return EmulatorProcess(device, proc, json.loads(line[6:]))
    proc.kill()
    raise EmulatorError(f"emulator {device!r} not ready within {timeout_s} s")


class EmulatedCell:
    """The EGM controller, ball world + tracker, catch sensor, thrower (and RWS) on 127.0.0.1.

    ``egm_target`` / ``tracker_target``: where the emulated robot and tracker send (the harness's
    endpoints, or a fault proxy in front of them)."""

    def __init__(self, cfg: EmulatorConfig, egm_target: tuple[str, int], tracker_target: tuple[str, int],
                 q0: np.ndarray, ball: BallParams | None = None, period_s: float = 0.004,
                 rws: bool = False, rws_hang: bool = False, max_s: float = 900.0):
        self.cfg = cfg
        self.max_s = max_s
        ball = ball or BallParams()
        sensor_p = spawn("sensor", {}, max_s)
        rws_p = spawn("rws", {"hang": rws_hang}, max_s) if rws else None
        self.sensor = await_ready("sensor", sensor_p)
        self.rws = await_ready("rws", rws_p) if rws_p is not None else None
        self.world = await_ready("tracker", spawn("tracker", {
            "tracker_addr": list(tracker_target), "rate_hz": cfg.tracker_rate_hz,
            "latency_s": cfg.tracker_latency_s, "noise_m": cfg.tracker_noise_m, "dropout": cfg.tracker_dropout,
            "seed": cfg.seed, "ball": dataclasses.asdict(ball),
            "model": cfg.tracker_model, "stereo": dataclasses.asdict(cfg.stereo),
            "frame_contact": cfg.frame_contact, "frame_restitution": cfg.frame_restitution,
            "frame_friction": cfg.frame_friction,
            "pocket_model": cfg.pocket_model, "mesh": dataclasses.asdict(cfg.mesh),
            "bus_addrs": [["127.0.0.1", self.sensor.ports["bus"]]],
        }, max_s))
        self.egm_cfg = {
            "sensor_addr": list(egm_target), "period_s": period_s, "dead_time_s": cfg.dead_time_s,
            "bandwidth_hz": cfg.bandwidth_hz, "damping": cfg.damping, "comm_timeout_s": cfg.comm_timeout_s,
            "jerk_limit_scale": cfg.jerk_limit_scale, "acceleration_limit_scale": cfg.acceleration_limit_scale,
            "max_speed_deviation_dps": cfg.max_speed_deviation_dps, "q0": [float(x) for x in q0],
            "feedback_latency_s": cfg.feedback_latency_s,
            "bus_addrs": [["127.0.0.1", self.world.ports["bus"]], ["127.0.0.1", self.sensor.ports["bus"]]],
        }
        egm_p = spawn("egm", self.egm_cfg, max_s)
        thrower_p = spawn("thrower", {"bus_addrs": [["127.0.0.1", self.world.ports["bus"]]], "seed": cfg.seed,
                                      "release_jitter_m_s": cfg.release_jitter_m_s}, max_s)
        self.egm = await_ready("egm", egm_p)
        self.thrower = await_ready("thrower", thrower_p)
        self._ctl = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._ctl.bind(("127.0.0.1", 0))

    # endpoints for the harness's configuration
    @property
    def sensor_url(self) -> str:
        return f"socket://127.0.0.1:{self.sensor.ports['serial']}"

    @property
    def thrower_port(self) -> int:
        return self.thrower.ports["port"]

    @property
    def rws_url(self) -> str | None:
        return f"http://127.0.0.1:{self.rws.ports['port']}" if self.rws else None

    def processes(self) -> list[EmulatorProcess]:
        return [p for p in (self.world, self.sensor, self.egm, self.thrower, self.rws) if p is not None]

    def egm_control(self, msg: dict, reply: bool = False, timeout_s: float = 1.0) -> dict | None:
        addr = ("127.0.0.1", self.egm.ports["control"])
        self._ctl.sendto(json.dumps(msg).encode(), addr)
        if not reply:
            return None
        self._ctl.settimeout(timeout_s)
        try:
            data, _ = self._ctl.recvfrom(65536)
        except socket.timeout:
            raise EmulatorError("the EGM emulator did not answer its control port") from None
        return json.loads(data)

    def egm_stats(self) -> dict:
        return self.egm_control({"cmd": "stats"}, reply=True)

    def restart_egm(self, q0=None) -> None:
        """Start a new EGM emulator process (after a kill) with the same configuration."""
        if self.egm.alive():
            self.egm.stop()
        cfg = dict(self.egm_cfg)
        if q0 is not None:
            cfg["q0"] = [float(x) for x in q0]
        self.egm = await_ready("egm", spawn("egm", cfg, self.max_s))

    def close(self) -> None:
        for p in self.processes():
            p.stop()
        self._ctl.close()
