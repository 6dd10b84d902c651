"""The EGM endpoint's 250 Hz setpoints against a scripted robot on loopback: a 75 Hz command
stream within the acceleration limits reaches the robot unchanged (speed reference included),
as sim's servo receives it; the 250 Hz filter still ramps a velocity step that breaks them."""

import socket
import time

import numpy as np
import pytest

from harness.protocols import CONTROL_PERIOD_S
from harness.robot import load_robot

from hardware.backend import _free_udp_port
from hardware.config import EgmConfig, SafetyConfig
from hardware.egm.codec import decode_sensor, encode_robot
from hardware.egm.endpoint import EgmEndpoint
from hardware.safety import SafetyLimits

ROBOT = load_robot()
LIMITS = SafetyLimits.from_robot(ROBOT, SafetyConfig())
PERIOD = 0.004
# a real-time loopback test on a shared 2-core machine: a stalled thread is the machine, not the code
pytestmark = [pytest.mark.realtime, pytest.mark.flaky(reruns=2, reruns_delay=1)]


@pytest.fixture()
def link():
    # a lenient watchdog and stale time: a stall of this shared machine must not turn a setpoint
    # into a hold (after which the next step starts from rest): the filter is what is tested
    cfg = EgmConfig(bind_host="127.0.0.1", port=_free_udp_port(), robot_host="127.0.0.1", rt_priority=0,
                    command_stale_s=0.5, watchdog_periods=50, feedback_timeout_s=1.0)
    endpoint = EgmEndpoint(cfg, LIMITS, ROBOT.fk)
    endpoint.open()
    robot = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    robot.bind(("127.0.0.1", 0))
    robot.settimeout(1.0)
    state = {"seq": 0, "t0": time.monotonic()}

    def cycle(q: np.ndarray) -> np.ndarray:
        """One robot cycle at ``q``: send an EgmRobot, return the EgmSensor answer's speedRef."""
        state["seq"] += 1
        clock_us = int((time.monotonic() - state["t0"]) * 1e6)
        robot.sendto(encode_robot(state["seq"], clock_us // 1000, clock_us, q, q, True, True, True),
                     ("127.0.0.1", cfg.port))
        data, _ = robot.recvfrom(65536)
        time.sleep(PERIOD)
        return decode_sensor(data).qd

    yield endpoint, cycle
    endpoint.close()
    robot.close()


def _ramp(n: int, accel_fraction: float) -> tuple[np.ndarray, np.ndarray]:
    """75 Hz commands from home whose speed grows by ``accel_fraction`` x qdd_max per period."""
    k = np.arange(n)[:, None]
    qd = accel_fraction * LIMITS.qdd_max * CONTROL_PERIOD_S * k * np.array([1, 1, -1, 1, 1, -1, 1])
    qd = np.clip(qd, -0.3, 0.3)  # slow: far from every position and speed limit
    q = ROBOT.home + np.cumsum(qd, axis=0) * CONTROL_PERIOD_S
    return q, qd


def test_commands_within_the_acceleration_limits_reach_the_robot_unchanged(link):
    endpoint, cycle = link
    cycle(ROBOT.home)  # the robot is known (hold by default)
    q, qd = _ramp(12, 0.9)
    replies = []
    for qk, qdk in zip(q, qd):
        endpoint.set_command(qk, qdk)
        replies += [cycle(ROBOT.home + 0 * qk) for _ in range(3)]
    # every setpoint carries one command's own speed reference, never an intermediate clamp
    worst = max(float(np.min(np.max(np.abs(qd - r), axis=1))) for r in replies)
    assert worst < 1e-9
    assert endpoint.snapshot()["clamp_acceleration"] == 0


def test_a_velocity_step_beyond_the_limits_is_still_ramped(link):
    endpoint, cycle = link
    cycle(ROBOT.home)
    step = np.zeros(7)
    step[2] = 3.0 * LIMITS.qdd_max[2] * CONTROL_PERIOD_S  # 3 x what one command period allows
    endpoint.set_command(ROBOT.home, np.zeros(7))
    cycle(ROBOT.home)
    endpoint.set_command(ROBOT.home, step)
    speeds = [cycle(ROBOT.home)[2] for _ in range(4)]
    # the step's first setpoint: one command period's worth of acceleration (more only if the
    # commands came late), short of the step; then at most qdd_max per EGM cycle up to it
    assert LIMITS.qdd_max[2] * CONTROL_PERIOD_S * (1 - 1e-9) <= speeds[0] < step[2]
    assert speeds[0] < speeds[1] <= step[2]
    assert endpoint.snapshot()["clamp_acceleration"] >= 2
