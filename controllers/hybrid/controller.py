"""``HybridController``: SQP drives the intercept, a learned policy the final approach, the
cradling primitive the catch.

The paper's "switch-over" future work (Sec. 6), as a phased controller over existing
controllers — composition, not a copy:

1. **intercept** phase: any registered controller (``controller.intercept``, the SQP config by
   default) plans and drives from the first tick;
2. at the **switch** — the first tick at which :func:`should_switch` holds — the **policy** phase
   (``controller.policy``, the BGS policy loaded from ``controller.checkpoint``) takes over with
   the commanded state in force and the recent joint history (``take_over``). The switch
   happens at most once per trial;
3. with ``cradle_on: contact`` (the default) the framework's **cradle** primitive
   (:mod:`harness.cradle`, the one SQP ends with) takes the policy's commanded state in force
   when the pocket's proximity sensor first sees the ball or the predicted closest approach is
   ``cradle_lead_s`` away (servo dead-time pre-compensation), to the end of the trial.
   ``cradle_on: never`` leaves the cradle to the policy (the design before the credible world:
   its learned cradle pulled the head away from the ball right after contact and bounced 49
   of 50 balls out, docs/tuning.md).

Switch signals, computed here from what any controller sees (:func:`switch_signals`): the
ball estimate, the predictor and the FK of the measured joints give the **time to intercept**
(time of the predicted ball's closest approach to the head, from now) and the **ball–head
distance**. The rule (``switch_rule``) compares them with the tunable thresholds
``switch_time_s`` / ``switch_distance_m`` (``time``, ``distance``, ``either``, ``both``);
with ``require_plan`` the intercept phase must have adopted a plan first
(``stats().failed`` is False). The thresholds are what ``tune=hybrid_switch`` learns.

Records: ``ControllerStats.mode`` is the phase active when the pocket's proximity sensor first
saw the ball (``intercept`` / ``policy`` / ``cradle``), else the phase at the end;
``switch_time_s`` the hand-over to the policy (nan if it never switched); status counts of the
intercept and policy phases are prefixed with their phase, plus ``switched`` and ``cradle``
(1 when that hand-over happened).

The phases are built through the plugin registry from their config nodes' ``_target_`` (this
package imports no other plugin).
"""

from __future__ import annotations

import math
import time
from collections import deque
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from harness import plugins
from harness.config import to_domain
from harness.cradle import Cradle, CradleParams
from harness.limits import JointLimits
from harness.protocols import Command, Controller, ControllerStats, Observation

SWITCH_RULES = ("time", "distance", "either", "both")
PHASES = ("intercept", "policy")  # the phases built from config nodes (the cradle is harness.cradle)
CRADLE_ON = ("contact", "never")


class Handover(Protocol):
    """A controller that can take over mid-trial (the policy phase)."""

    def take_over(self, recent: list[Observation], command: Command) -> None: ...


@dataclass(frozen=True)
class SwitchSignals:
    """What the switch rule looks at (s, m); nan when there is no usable ball estimate."""

    time_to_intercept_s: float
    distance_m: float


def switch_signals(obs: Observation, head_pos: np.ndarray, predictor: Any, horizon_s: float = 1.0,
                   step_s: float = 0.005, min_measurements: int = 5) -> SwitchSignals:
    """Time until the predicted ball passes closest to the head's current position ``head_pos``
    (3,), and the distance between them now (the ball predicted to ``obs.t``)."""
    ball = obs.ball
    if ball is None or ball.n_measurements < min_measurements:
        return SwitchSignals(math.nan, math.nan)
    ts = obs.t + np.arange(0.0, horizon_s + 1e-12, step_s)
    p = predictor.predict(ball.position, ball.velocity, ball.stamp, ts).position
    d = np.linalg.norm(np.asarray(p) - np.asarray(head_pos)[None, :], axis=1)
    return SwitchSignals(float(ts[int(np.argmin(d))] - obs.t), float(d[0]))


def should_switch(signals: SwitchSignals, rule: str, time_s: float, distance_m: float) -> bool:
    """The switch rule (nan signals never switch)."""
    near_t = signals.time_to_intercept_s <= time_s  # False for nan
    near_d = signals.distance_m <= distance_m
    return {"time": near_t, "distance": near_d, "either": near_t or near_d, "both": near_t and near_d}[rule]


def phase_config(node: dict, where: str) -> tuple[plugins.Entry, Any]:
    """The registry entry of a phase's config node (``_target_`` + fields) and its validated config."""
    values = dict(node)
    target = values.pop("_target_", None)
    entries = [e for e in plugins.discover().entries(plugins.CONTROLLER) if e.target == target]
    if not entries:
        known = [e.target for e in plugins.discover().entries(plugins.CONTROLLER)]
        raise ValueError(f"{where}._target_ must be a registered controller (one of {known}), got {target!r}")
    try:
        return entries[0], to_domain(entries[0].schema, values)
    except (ValueError, TypeError) as exc:
        raise ValueError(f"{where}: {exc}") from None


def build_phase(node: dict, robot: Any, predictor: Any, where: str) -> Controller:
    """A controller from its config node through the plugin registry."""
    entry, config = phase_config(node, where)
    return entry.load()(config, robot=robot, predictor=predictor)


def cradle_params(config: Any) -> CradleParams:
    """The hybrid's cradle parameters (``controller.cradle_*``; the YAML takes the intercept's)."""
    return CradleParams(t_s=config.cradle_t_s, k_v=config.cradle_k_v, k_w=config.cradle_k_w,
                        v_c=config.cradle_v_c, damping=config.cradle_damping)


class HybridController:
    """Implements ``harness.protocols.Controller`` (see the module docstring)."""

    def __init__(self, config: Any, robot: Any, predictor: Any):
        self.config = config
        self.name = config.name
        self.robot = robot
        self.predictor = predictor
        self.intercept = build_phase(config.intercept, robot, predictor, "controller.intercept")
        self.policy = build_phase(config.policy, robot, predictor, "controller.policy")
        if not callable(getattr(self.policy, "take_over", None)):
            raise ValueError(f"controller.policy ({type(self.policy).__name__}) cannot take over mid-trial "
                             "(needs take_over(recent, command))")
        limits = JointLimits.from_robot(robot).with_acceleration_scale(config.cradle_acc_scale)
        self.cradle = Cradle(robot, cradle_params(config), limits)
        self.last_foreground_s = 0.0
        self._recent: deque[Observation] = deque(maxlen=32)
        self._reset_state()

    def _reset_state(self) -> None:
        self.phase = "intercept"
        self.switch_time_s = math.nan
        self.cradle_time_s = math.nan
        self._last_cmd: Command | None = None
        self._last_t = math.nan
        self._phase_at_contact = ""
        self._recent.clear()
        self.cradle.reset()

    def reset(self, first: Observation) -> None:
        self._reset_state()
        self.cradle.params = cradle_params(self.config)  # a tuner may have replaced the config
        self.intercept.reset(first)
        self.policy.reset(first)

    def _signals(self, obs: Observation) -> SwitchSignals:
        c = self.config
        head, _ = self.robot.fk(np.asarray(obs.q, float))
        return switch_signals(obs, head, self.predictor, c.signal_horizon_s, min_measurements=c.min_measurements)

    def _switch_now(self, obs: Observation) -> bool:
        c = self.config
        if c.require_plan and self.intercept.stats().failed:
            return False
        return should_switch(self._signals(obs), c.switch_rule, c.switch_time_s, c.switch_distance_m)

    def _cradle_now(self, obs: Observation) -> bool:
        if self.config.cradle_on == "never":
            return False
        return bool(obs.proximity) or self._signals(obs).time_to_intercept_s <= self.config.cradle_lead_s

    def act(self, obs: Observation) -> Command:
        t_start = time.perf_counter()
        if obs.proximity and not self._phase_at_contact:
            self._phase_at_contact = self.phase
        if self.phase == "intercept" and self._last_cmd is not None and self._switch_now(obs):
            self.policy.take_over(list(self._recent), self._last_cmd)
            self.phase = "policy"
            self.switch_time_s = float(obs.t)
        elif self.phase == "policy" and self._cradle_now(obs):
            # the policy's last command was the state for this tick: continue from it
            self.cradle.start(self._last_t, self._last_cmd.q, self._last_cmd.qd)
            self.phase = "cradle"
            self.cradle_time_s = float(obs.t)
        t_phase = time.perf_counter()
        if self.phase == "cradle":
            cmd = self.cradle.advance(float(obs.t))
            inner = None
        else:
            active = self.intercept if self.phase == "intercept" else self.policy
            cmd = active.act(obs)
            inner = getattr(active, "last_foreground_s", None)  # a phase simulating a background planner
        phase_wall = time.perf_counter() - t_phase
        self.last_foreground_s = (t_phase - t_start) + (phase_wall if inner is None else min(phase_wall, float(inner)))
        self._recent.append(obs)
        self._last_cmd = cmd
        self._last_t = float(obs.t)
        return cmd

    def stats(self) -> ControllerStats:
        a, b = self.intercept.stats(), self.policy.stats()
        counts = {f"intercept.{k}": v for k, v in a.status_counts.items()}
        if self.phase != "intercept":
            counts.update({f"policy.{k}": v for k, v in b.status_counts.items()})
            counts["switched"] = 1
        if self.phase == "cradle":
            counts["cradle"] = 1
        solve = list(a.solve_times_s) + (list(b.solve_times_s) if self.phase != "intercept" else [])
        return ControllerStats(
            solve_times_s=solve, status_counts=counts, mode=self._phase_at_contact or self.phase,
            failed=a.failed and self.phase == "intercept", switch_time_s=self.switch_time_s,
        )

    def close(self) -> None:
        self.intercept.close()
        self.policy.close()
