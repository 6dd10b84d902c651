"""Loopback emulators of the cell, each its own process (``python -m hardware.emulate <device>``).

* ``egm`` -- the IRC5 side of EGM: 250 Hz ``EgmRobot`` (seqno, tm, feedBack time, motor / MCI /
  RAPID states), joints from a second-order servo with a dead time, ``MaxSpeedDeviation`` on the
  speed reference, and ``CommTimeout``: no ``EgmSensor`` for that long -> the robot stops and
  reports MCI_STOPPED until the stream returns (what a RAPID loop around EGMRunJoint does).
* ``tracker`` -- the ball world and the stereo tracker: the released ball flies by
  :func:`harness.ball.rk4_step` (drag, Magnus), is deflected by the head's rigid frame (sim's
  URDF boxes, :mod:`harness.pocket_geometry`), meets sim's compliant mesh pocket (the same law,
  :mod:`harness.pocket_contact`: held, bounced out or dropped; ``pocket_model=kinematic``: caught
  once its centre enters the pocket volume), lies still on the floor, and is published as
  tracker datagrams with noise, dropouts and latency.
* ``sensor`` -- the pocket's proximity sensor on a TCP port (``socket://`` for pyserial):
  :meth:`harness.robot.RobotModel.in_pocket` of the emulated ball and the FK of the emulated
  joints, 500 lines/s.
* ``thrower`` -- the trigger: arm with the ledger's throw, fire -> the release goes to the world.
* ``rws`` -- a minimal Robot Web Services server (start/stop RAPID), optionally hung.

They talk to each other over a loopback JSON "bus" (hardware/emulate/bus.py); the harness sees
only the real protocols. :class:`hardware.emulate.cell.EmulatedCell` starts and stops them.
"""
