"""The emulated EGM servo in its parity configuration is sim's drive model: the same command
stream gives the same joint trajectory as :class:`sim.servo.Servo`, limits active throughout."""

import numpy as np
import pytest

from harness.robot import load_robot
from sim.servo import ActuatorConfig, Servo, ServoLimits

from hardware.config import EmulatorConfig
from hardware.emulate.servo import ServoParams, ServoState, follow_advance

ROBOT = load_robot()


def _emulator_params(bandwidth_hz: float) -> ServoParams:
    return ServoParams(bandwidth_hz, 1.0, 0.0, np.asarray(ROBOT.qd_max), np.asarray(ROBOT.qdd_max),
                       np.asarray(ROBOT.jerk_max), np.asarray(ROBOT.q_min), np.asarray(ROBOT.q_max))


@pytest.mark.parametrize("bandwidth_hz", [10.0, 4.0])
def test_parity_servo_follows_sims_drive_model(bandwidth_hz):
    sim = Servo(ActuatorConfig(dead_time_s=0.0, bandwidth_hz=bandwidth_hz), ServoLimits.from_robot(ROBOT))
    q0 = ROBOT.home.copy()
    sim.reset(q0)
    emu, params = ServoState.at_rest(q0), _emulator_params(bandwidth_hz)
    rng = np.random.default_rng(1)
    span = 0.004  # one EGM cycle; a new command every 3 cycles (on both tick grids)
    t, t_e, q_c, qd_c = 0.0, 0.0, q0.copy(), np.zeros(7)
    worst = 0.0
    for k in range(150):
        if k % 3 == 0:
            t_e = t
            q_c = np.clip(q0 + rng.uniform(-0.8, 0.8, 7), ROBOT.q_min, ROBOT.q_max)  # steps the limits must shape
            qd_c = rng.uniform(-1.5, 1.5, 7)
            sim.command(t_e, q_c, qd_c)
        follow_advance(emu, q_c + qd_c * (t - t_e), qd_c, span, params)
        t += span
        sim.advance(t)
        ref = sim.state_at(t)
        worst = max(worst, float(np.max(np.abs(np.asarray(ref.q) - emu.q))),
                    float(np.max(np.abs(np.asarray(ref.qd) - emu.qd))))
    assert sim.counts().limited_ticks > 0.5 * sim.counts().ticks  # the limits did act
    assert worst < 1e-9


def test_jerk_limited_emulator_needs_the_critically_damped_loop():
    with pytest.raises(ValueError, match="backend.emulator.damping"):
        EmulatorConfig(jerk_limit_scale=1.0, damping=0.7)
    with pytest.raises(ValueError, match="backend.emulator.jerk_limit_scale"):
        EmulatorConfig(jerk_limit_scale=-1.0)
