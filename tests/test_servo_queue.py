"""The servo's command queue (sim.servo, compiled ``_queue``): commands ordered by effective time,
a command after any queued one of the same time, and the queue growing past its capacity."""

import numpy as np

from sim.servo import _NCMD, ActuatorConfig, Servo, ServoLimits

UNLIMITED = ServoLimits((-10.0,) * 7, (10.0,) * 7, (1e6,) * 7, (1e6,) * 7, (1e9,) * 7)


def test_commands_are_queued_by_effective_time_stably_and_past_the_capacity():
    servo = Servo(ActuatorConfig(model="servo"), UNLIMITED)
    servo.reset(np.zeros(7))
    rng = np.random.default_rng(3)
    times = rng.choice(np.arange(1, 200) * 0.005, size=600)  # repeats: equal effective times
    queued = [(0.0, -1)]  # reset's hold command
    for k, t in enumerate(times):
        servo.command(float(t), np.full(7, float(k)), np.arange(7) * 0.5 + k)  # a float64 array
        queued.append((float(t), k))
    n = int(servo._buf[_NCMD])
    assert n == len(queued) > 256  # grown past the initial capacity
    expected = sorted(queued, key=lambda item: item[0])  # stable: same time, queue order
    cmds = servo._cmds[:n]
    np.testing.assert_array_equal(cmds[:, 0], [t for t, _ in expected])
    np.testing.assert_array_equal(cmds[1:, 1], [k for _, k in expected[1:]])
    np.testing.assert_array_equal(cmds[1:, 8:], [np.arange(7) * 0.5 + k for _, k in expected[1:]])


def test_list_and_integer_commands_are_converted_to_floats():
    servo = Servo(ActuatorConfig(model="servo"), UNLIMITED)
    servo.reset(np.zeros(7))
    servo.command(0.01, [1, 2, 3, 4, 5, 6, 7], np.zeros(7, dtype=int))
    np.testing.assert_array_equal(servo._cmds[1, 1:8], np.arange(1.0, 8.0))
    np.testing.assert_array_equal(servo._cmds[1, 8:], 0.0)
