"""Issue 9 diagnosis: why SQP bounces the ball out of the mesh pocket on slower throws.

Runs SQP on the credible world (backend=sim defaults) with the study's timing
(``controller.latency_mode=paper loop.latency_mode=modelled``), seed 0, on ``thrower=slow``
and ``thrower=mechanical``, and records the ball against the head at the physics rate through
the contact (a probe wrapped around the backend's physics step; nothing in the simulator is
changed). Per trial (head frame: origin at the mouth centre, y into the pocket, x toward the
scoop):

* first contact with the inside of the pocket: where (x, z vs the centre and the rim), the
  ball's normal / tangential speed relative to the head, the head's speed along its y;
* the planned catch vs what happened: the plan's t_f and the time of first contact, the
  commanded vs the actual head at t_f (dead time + servo lag), the cradle's start;
* after contact: the head's acceleration along y (does the head pull back, stop, or push?),
  how deep the ball sinks, how fast it leaves (the rebound), and when.

Then each hypothesis as one override on 50 throws of each thrower: catch rate with its 95 %
Clopper-Pearson interval and the failure taxonomy.

    python benchmarks/slow_diagnosis.py                      # everything (~15 min on 1 core)
    python benchmarks/slow_diagnosis.py --trials 10 --sections probe
    python benchmarks/slow_diagnosis.py --sections overrides --only "controller.command_lead_s=0.04"

Writes ``benchmarks/results/slow_diagnosis.json`` (``--out``) and figures to
``/work/runs/g/`` (``--figures``; skipped with ``--no-figures``).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections import Counter
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import pybullet as p
from hydra import compose, initialize_config_dir

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from harness.ball import Predictor  # noqa: E402
from harness.config import register, validate  # noqa: E402
from harness.loop import RunIdentity, run_trial  # noqa: E402
from harness.records import git_commit  # noqa: E402
from harness.robot import load_robot  # noqa: E402
from harness.run import build_backend, build_controller  # noqa: E402
from harness.stats import clopper_pearson  # noqa: E402
from harness.throws import make_ledger  # noqa: E402

STUDY = ["controller=sqp", "backend=sim", "controller.latency_mode=paper", "loop.latency_mode=modelled"]
THROWERS = ("slow", "mechanical")
# One hypothesis per entry: (label, overrides on top of STUDY)
OVERRIDES: list[tuple[str, list[str]]] = [
    ("baseline", []),
    ("dead time pre-compensated (command_lead 40 ms)", ["controller.command_lead_s=0.04"]),
    ("no dead time", ["backend.actuator.dead_time_s=0"]),
    ("catch speed v_c = 0", ["controller.v_c=0.0"]),
    ("catch speed v_c = 1.0", ["controller.v_c=1.0"]),
    ("catch speed v_c = 1.5", ["controller.v_c=1.5"]),
    ("cradle slow-down t_s = 0.6 s", ["controller.cradle_t_s=0.6"]),
    ("cradle gains k_v = k_w = 5", ["controller.cradle_k_v=5", "controller.cradle_k_w=5"]),
    ("cradle rotation gain k_w = 2", ["controller.cradle_k_w=2"]),
    ("pocket edge stiffness cap 5x", ["backend.net.edge_stiffness_max_ratio=5"]),
    ("pocket damping lam 6000", ["backend.net.hunt_crossley_n_s_per_m2=6000"]),
    ("rigid dead bucket (legacy)", ["backend.net.model=rigid"]),
    # conf/tune/tuned/sqp_cma.yaml (commit c746400, tuned on mechanical throws), as plain overrides
    ("sqp_tuned values (CMA-ES on mechanical)", [
        "controller.w_p=67.62748311563911", "controller.w_v=0.6350911109722038", "controller.lam=3.558475066284176",
        "controller.v_c=1.7358993699615528", "controller.command_lead_s=0.008307230869180398",
        "controller.replan_stop_s=0.11005041340424182", "controller.cradle_t_s=0.11934240218886169",
        "controller.cradle_k_v=28.187291880400252"]),
    ("command_lead 40 ms + cradle rotation gain k_w = 2", ["controller.command_lead_s=0.04", "controller.cradle_k_w=2"]),
]
SCOOP_END_M = 0.075  # m, head x beyond which the ball lies in the scoop end of the pocket (opening ends at 0.125)
CLIENT_SCALARS = ("t", "ball_pos", "ball_vel", "q", "qd", "in_contact", "side", "frame_contact", "near")


@dataclass(frozen=True)
class ContactFeatures:
    """What one trial's ball did against the head (head frame, SI units; nan if not reached)."""

    trial: int
    outcome: str
    mode: str  # SQP's catch pose ("left" / "right")
    first_touch: str  # "net" / "frame" / ""
    t_contact_s: float  # first physics step with a pocket or frame contact
    t_f_plan_s: float  # the plan in force at the end: its catch time
    contact_minus_tf_s: float  # + = the ball meets the head after the planned catch time
    impact_x_m: float  # ball centre at first contact, along the shaft (opening +-0.125)
    impact_z_m: float  # across the head (opening +-0.08)
    rim_margin_m: float  # distance of the ball centre inside the nearest edge of the opening
    v_normal_mps: float  # ball speed relative to the head into the pocket (+y) at contact
    v_tangential_mps: float  # ... along the mouth plane
    incidence_deg: float  # angle between the relative velocity and head +y
    head_speed_y_mps: float  # head velocity along its own y at contact (+ = moving away, with the ball)
    ball_speed_mps: float  # world speed of the ball at contact
    ball_descent_deg: float  # the ball's world velocity below the horizontal at contact
    head_acc_y_mps2: float  # mean head acceleration along y over 40 ms after contact (- = braking)
    max_sink_m: float  # deepest ball-centre y while in contact (rest: ~0.033; sensor volume ends at 0.06)
    rebound_normal_mps: float  # fastest relative speed out of the pocket (-y) within 150 ms after contact
    exit_rel_speed_mps: float  # relative speed when the ball centre leaves the pocket volume for good (nan: stays)
    cmd_vs_actual_at_tf_m: float  # |commanded - actual head position| at t_f (dead time + servo)
    ball_vs_head_at_tf_m: float  # |ball centre - head origin| at t_f, actual
    head_y_world_z: float  # z component of head y at contact (-1: mouth facing up)
    gravity_x_mps2: float  # gravity along head x (toward the scoop) at contact
    gravity_y_mps2: float  # gravity along head y (into the pocket) at contact
    gravity_z_mps2: float  # gravity along head z at contact
    min_y_after_m: float  # shallowest ball-centre y within 150 ms after contact (mouth: 0)
    max_abs_x_after_m: float  # farthest ball centre along the shaft within 150 ms after contact
    plan_head_vy_tf_mps: float  # the plan's commanded head velocity along its y at t_f (the OCP's target: v_c)
    plan_head_speed_tf_mps: float  # |commanded head velocity| at t_f
    net_point_vy_min_mps: float  # slowest (most negative) velocity along head y of the pocket's material point under the ball, 300 ms after contact (- = the net moves toward the mouth under the ball)
    head_w_peak_radps: float  # peak actual head angular speed within 150 ms after contact
    t_to_scoop_end_s: float  # time from first contact until the ball centre passes x = 75 mm (the stiff, shallow scoop end)
    net_vy_at_scoop_mps: float  # velocity along head y of the net under the ball when it reaches the scoop end (- = toward the mouth)
    t_net_swing_peak_s: float  # time from first contact to the fastest motion of the net under the ball toward the mouth (0-300 ms)
    exit_after_contact_s: float  # time from first contact to leaving the pocket volume for good (nan: stays)
    exit_face: str  # where the ball centre left the pocket volume for good: "mouth", "x+", "x-", "z+", "z-", "back", ""


class PhysicsProbe:
    """Wraps a PyBulletBackend's physics step and samples the ball, the joints and the pocket
    contact state after every step while the ball is near the head."""

    def __init__(self, backend):
        self.be = backend
        self.rows: dict[str, list] = {k: [] for k in CLIENT_SCALARS}
        self._orig = backend._physics_step
        backend._physics_step = self._step

    def clear(self) -> None:
        for v in self.rows.values():
            v.clear()

    def _step(self) -> None:
        self._orig()
        be, pocket = self.be, self.be.pocket
        if not pocket._near:
            return
        c, ball = be.client, be._ball_id
        pos, _ = p.getBasePositionAndOrientation(ball, physicsClientId=c)
        vel, _ = p.getBaseVelocity(ball, physicsClientId=c)
        q, qd = be._joint_state()
        frame = any(cp[4] == pocket.frame_link and cp[9] > 0.0
                    for cp in p.getContactPoints(bodyA=ball, bodyB=be._robot_id, physicsClientId=c))
        r = self.rows
        r["t"].append(be.t)
        r["ball_pos"].append(pos)
        r["ball_vel"].append(vel)
        r["q"].append(q)
        r["qd"].append(qd)
        r["in_contact"].append(bool(pocket._in_contact))
        r["side"].append(int(pocket._side))
        r["frame_contact"].append(frame)
        r["near"].append(True)

    def arrays(self) -> dict[str, np.ndarray]:
        return {k: np.asarray(v) for k, v in self.rows.items()}


def compose_run(overrides: list[str]):
    register()
    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base="1.3"):
        cfg = compose(config_name="config", overrides=overrides)
    return validate(cfg)


def _nan_features(trial: int, outcome: str, mode: str, t_f: float) -> ContactFeatures:
    nan = math.nan
    return ContactFeatures(trial, outcome, mode, "", nan, t_f, nan, nan, nan, nan, nan, nan, nan, nan, nan,
                           nan, nan, nan, nan, nan, nan, nan, nan, nan, nan, nan, nan, nan, nan, nan, nan, nan, nan, nan, nan, nan, "")


def contact_features(robot, probe: dict[str, np.ndarray], record, trace, plan, geom) -> ContactFeatures:
    """Per-trial contact features from the probe's samples (see :class:`ContactFeatures`)."""
    t_f = plan.t_f if plan is not None else math.nan
    if not len(probe["t"]):
        return _nan_features(record.trial, record.outcome, record.controller_mode, t_f)
    t = probe["t"]
    P, R, V, W, rel, v_point = _head_kinematics(robot, probe)
    local = np.einsum("bji,bj->bi", R, rel)  # head-frame ball centre
    vrel = np.einsum("bji,bj->bi", R, probe["ball_vel"] - v_point)
    net = probe["in_contact"] & (probe["side"] > 0)
    back = probe["in_contact"] & (probe["side"] < 0)
    touch = net | back | probe["frame_contact"]
    if not touch.any():
        return _nan_features(record.trial, record.outcome, record.controller_mode, t_f)
    i0 = int(np.flatnonzero(touch)[0])
    first = "net" if net[i0] else "frame"
    ib = max(i0 - 1, 0)  # the step before: the approach state
    lv = vrel[ib]
    speed = float(np.linalg.norm(lv))
    y_h = R[ib][:, 1]
    bv = probe["ball_vel"][ib]
    # head acceleration along its y over 40 ms after contact
    j40 = int(np.searchsorted(t, t[i0] + 0.04))
    j40 = min(j40, len(t) - 1)
    acc_y = float((V[j40] - V[i0]) @ R[i0][:, 1] / max(t[j40] - t[i0], 1e-9)) if j40 > i0 else math.nan
    j150 = min(int(np.searchsorted(t, t[i0] + 0.15)), len(t) - 1)
    window = slice(i0, j150 + 1)
    sink = float(np.max(local[window][net[window], 1])) if net[window].any() else math.nan
    rebound = float(max(0.0, -np.min(vrel[window, 1])))
    lo, hi = robot.pocket_volume
    inside = np.all((local >= lo) & (local <= hi), axis=1)
    after = np.flatnonzero(inside[i0:])
    exit_speed, exit_face, exit_t = math.nan, "", math.nan
    if after.size:
        last_in = i0 + int(after[-1])
        if last_in < len(t) - 1:
            exit_speed = float(np.linalg.norm(vrel[last_in + 1]))
            exit_t = float(t[last_in + 1] - t[i0])
            out = local[last_in + 1]
            faces = [("mouth", lo[1] - out[1]), ("back", out[1] - hi[1]), ("x+", out[0] - hi[0]),
                     ("x-", lo[0] - out[0]), ("z+", out[2] - hi[2]), ("z-", lo[2] - out[2])]
            exit_face = max(faces, key=lambda f: f[1])[0]
    g_head = R[ib].T @ np.array([0.0, 0.0, -9.81])
    j300 = min(int(np.searchsorted(t, t[i0] + 0.3)), len(t) - 1)
    swing = slice(i0, j300 + 1)
    net_vy = np.einsum("bi,bi->b", v_point, R[:, :, 1])
    t_swing = float(t[i0 + int(np.argmin(net_vy[swing]))] - t[i0])
    scoop = np.flatnonzero(local[i0:j300 + 1, 0] > SCOOP_END_M)
    t_scoop = float(t[i0 + int(scoop[0])] - t[i0]) if scoop.size else math.nan
    net_at_scoop = float(net_vy[i0 + int(scoop[0])]) if scoop.size else math.nan
    x, z = float(local[ib, 0]), float(local[ib, 2])
    margin = float(min(geom.x_max - x, x - geom.x_min, geom.z_max - z, z - geom.z_min))
    cmd_err = ball_err = plan_vy = plan_speed = math.nan
    if plan is not None and np.isfinite(t_f):
        k = int(np.argmin(np.abs(t - t_f)))
        if abs(t[k] - t_f) < 0.01:
            try:  # the plan decoder's module (moved in the SQP package's split)
                from controllers.sqp.stages import decode
            except ImportError:
                from controllers.sqp.problem import decode

            state = decode(plan, t_f)  # a (q, qd) tuple, or a state with .q after the split
            q_plan = state.q if hasattr(state, "q") else state[0]
            qd_plan = state.qd if hasattr(state, "qd") else state[1]
            _, R_plan, J_plan = robot.fk_and_jacobian(q_plan)
            v_plan = J_plan[:3] @ qd_plan
            plan_vy, plan_speed = float(v_plan @ R_plan[:, 1]), float(np.linalg.norm(v_plan))
            cmd_err = float(np.linalg.norm(robot.fk(q_plan)[0] - P[k]))
            ball_err = float(np.linalg.norm(rel[k]))
    return ContactFeatures(
        trial=record.trial, outcome=record.outcome, mode=record.controller_mode, first_touch=first,
        t_contact_s=float(t[i0]), t_f_plan_s=t_f, contact_minus_tf_s=float(t[i0] - t_f),
        impact_x_m=x, impact_z_m=z, rim_margin_m=margin,
        v_normal_mps=float(lv[1]), v_tangential_mps=float(math.hypot(lv[0], lv[2])),
        incidence_deg=math.degrees(math.acos(max(-1.0, min(1.0, lv[1] / speed)))) if speed > 0 else math.nan,
        head_speed_y_mps=float(V[ib] @ y_h), ball_speed_mps=float(np.linalg.norm(bv)),
        ball_descent_deg=math.degrees(math.atan2(-bv[2], math.hypot(bv[0], bv[1]))),
        head_acc_y_mps2=acc_y, max_sink_m=sink, rebound_normal_mps=rebound, exit_rel_speed_mps=exit_speed,
        cmd_vs_actual_at_tf_m=cmd_err, ball_vs_head_at_tf_m=ball_err, head_y_world_z=float(y_h[2]),
        gravity_x_mps2=float(g_head[0]), gravity_y_mps2=float(g_head[1]), gravity_z_mps2=float(g_head[2]),
        min_y_after_m=float(np.min(local[window, 1])), max_abs_x_after_m=float(np.max(np.abs(local[window, 0]))),
        plan_head_vy_tf_mps=plan_vy, plan_head_speed_tf_mps=plan_speed,
        net_point_vy_min_mps=float(np.min(net_vy[swing])),
        head_w_peak_radps=float(np.max(np.linalg.norm(W[window], axis=1))),
        t_to_scoop_end_s=t_scoop, net_vy_at_scoop_mps=net_at_scoop, t_net_swing_peak_s=t_swing, exit_after_contact_s=exit_t, exit_face=exit_face,
    )


def _head_kinematics(robot, probe: dict[str, np.ndarray]):
    """Per probe sample: head origin P (T, 3), rotation R (T, 3, 3), linear velocity V (T, 3),
    angular velocity W (T, 3), ball centre
    relative to the head origin ``rel`` (T, 3), and the velocity of the head's material point
    under the ball (T, 3), world frame."""
    Q, QD = probe["q"], probe["qd"]
    P, R = robot.fk_pose_batch(Q)
    J = np.array([robot.jacobian(q) for q in Q])
    V = np.einsum("bij,bj->bi", J[:, :3], QD)
    W = np.einsum("bij,bj->bi", J[:, 3:], QD)
    rel = probe["ball_pos"] - P
    return P, R, V, W, rel, V + np.cross(W, rel)


def head_frame_series(robot, probe: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Time series of the ball in the head frame (t, centre (T, 3), relative velocity (T, 3)),
    the pocket's material-point velocity under the ball along head y and the head's |omega|."""
    _, R, _, W, rel, v_point = _head_kinematics(robot, probe)
    return {"t": probe["t"], "local": np.einsum("bji,bj->bi", R, rel),
            "vrel": np.einsum("bji,bj->bi", R, probe["ball_vel"] - v_point),
            "net_vy": np.einsum("bi,bi->b", v_point, R[:, :, 1]), "w": np.linalg.norm(W, axis=1),
            "contact": probe["in_contact"]}


def trace_figure(cases: list[tuple[str, str, int, list[str]]], path: Path) -> str:
    """Ball depth and position along the shaft, and the net's velocity under the ball, against
    time since first contact, for a few (label, thrower, trial, overrides) cases."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(3, 1, figsize=(9, 10), sharex=True)
    for label, thrower, trial, extra in cases:
        keep: list = []
        records, _ = run_condition(thrower, extra, 1, start=trial, keep=keep)
        if not keep:
            continue
        s = keep[0]
        i0 = int(np.flatnonzero(s["contact"])[0]) if s["contact"].any() else 0
        tt = (s["t"] - s["t"][i0]) * 1e3
        name = f"{label}: {thrower} #{trial} {records[0].outcome}"
        axes[0].plot(tt, s["local"][:, 1] * 1e3, label=name)
        axes[1].plot(tt, s["local"][:, 0] * 1e3, label=name)
        axes[2].plot(tt, s["net_vy"], label=name)
    axes[0].axhline(-5, color="k", lw=0.8, ls="--")
    axes[0].axhline(60, color="k", lw=0.8, ls="--")
    axes[0].set_ylabel("ball centre depth y, mm\n(pocket volume -5..60)")
    axes[1].set_ylabel("ball centre x (toward scoop), mm\n(opening +-125)")
    axes[2].set_ylabel("net velocity under the ball\nalong head y, m/s (- = toward mouth)")
    axes[2].set_xlabel("time since first contact, ms")
    for ax in axes:
        ax.grid(alpha=0.3)
        ax.set_xlim(-20, 500)
    axes[0].legend(fontsize=7)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return str(path)


def run_condition(thrower: str, extra: list[str], trials: int, seed: int = 0, probe: bool = True,
                  start: int = 0, keep: list | None = None):
    """Run throws ``start .. start + trials - 1`` of ``thrower`` with STUDY + ``extra``;
    (records, features). ``keep``: a list that receives each trial's head-frame time series."""
    from sim.net import load_pocket_geometry

    run = compose_run([*STUDY, f"thrower={thrower}", f"seed={seed}", f"trials={trials}", *extra])
    robot = load_robot()
    geom = load_pocket_geometry(ROOT / "harness/assets/robot.urdf", ROOT / "harness/assets/robot.yaml")
    be = build_backend(run, robot)
    ctl = build_controller(run, robot, Predictor(model=run.predictor_model, ball=run.ball))
    pr = PhysicsProbe(be) if probe else None
    ident = RunIdentity(seed=seed, controller="sqp", thrower=thrower, backend="sim", config_hash=run.config_hash)
    records, feats = [], []
    try:
        for throw in make_ledger(run.thrower, seed, trials, robot.workspace(), run.ball, start=start):
            if pr is not None:
                pr.clear()
            rec, trace = run_trial(ctl, be, throw, robot, run.loop, ident)
            records.append(rec)
            if pr is not None and rec.reachable:
                plan = ctl._active.plan if ctl._active is not None else None
                feats.append(contact_features(robot, pr.arrays(), rec, trace, plan, geom))
                if keep is not None:
                    keep.append(head_frame_series(robot, pr.arrays()))
    finally:
        ctl.close()
        be.close()
    return records, feats


def rate_row(records) -> dict:
    reach = [r for r in records if r.reachable]
    k, n = sum(r.caught for r in reach), len(reach)
    lo, hi = clopper_pearson(k, n)
    return {"caught": k, "n": n, "rate": k / n if n else math.nan, "cp95": [lo, hi],
            "outcomes": dict(Counter(r.outcome for r in reach)),
            "by_trial": {int(r.trial): r.outcome for r in reach}}


def summarise_features(feats: list[ContactFeatures]) -> dict:
    """Median (and quartiles) of every feature per outcome group (caught / bounce_out / other)."""
    out = {}
    groups: dict[str, list[ContactFeatures]] = {}
    for f in feats:
        groups.setdefault(f.outcome, []).append(f)
    for name, fs in sorted(groups.items()):
        g = {"n": len(fs), "first_touch": dict(Counter(f.first_touch for f in fs)),
             "exit_face": dict(Counter(f.exit_face for f in fs)),
             "mode": dict(Counter(f.mode for f in fs))}
        for key in ContactFeatures.__dataclass_fields__:
            vals = np.array([getattr(f, key) for f in fs], dtype=object)
            if key in ("trial", "outcome", "mode", "first_touch", "exit_face"):
                continue
            v = np.array([x for x in vals if isinstance(x, float) and math.isfinite(x)])
            if v.size:
                q1, med, q3 = np.percentile(v, [25, 50, 75])
                g[key] = {"median": round(float(med), 4), "q25": round(float(q1), 4), "q75": round(float(q3), 4)}
        out[name] = g
    return out


def separation(feats: list[ContactFeatures]) -> dict:
    """How well each feature separates caught from bounce-out trials: the rank AUC
    P(feature of a bounce-out > feature of a caught trial) (0.5: no separation; ties count half)."""
    out = {}
    caught = [f for f in feats if f.outcome == "caught"]
    bounced = [f for f in feats if f.outcome == "bounce_out"]
    if not caught or not bounced:
        return out
    for key, fld in ContactFeatures.__dataclass_fields__.items():
        if fld.type not in ("float", float):
            continue
        a = np.array([getattr(f, key) for f in bounced], float)
        b = np.array([getattr(f, key) for f in caught], float)
        a, b = a[np.isfinite(a)], b[np.isfinite(b)]
        if a.size and b.size:
            diff = a[:, None] - b[None, :]
            out[key] = round(float(np.mean((diff > 0) + 0.5 * (diff == 0))), 3)
    return dict(sorted(out.items(), key=lambda kv: -abs(kv[1] - 0.5)))


def figures(feats_by: dict[str, list[ContactFeatures]], out_dir: Path) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir.mkdir(parents=True, exist_ok=True)
    paths = []
    pairs = [("v_normal_mps", "rebound_normal_mps"), ("impact_x_m", "impact_z_m"),
             ("contact_minus_tf_s", "head_acc_y_mps2"), ("head_speed_y_mps", "max_sink_m")]
    fig, axes = plt.subplots(2, 2, figsize=(11, 9))
    colours = {"caught": "tab:green", "bounce_out": "tab:red", "rim_hit": "tab:orange", "missed": "tab:grey"}
    markers = {"slow": "o", "mechanical": "^"}
    for ax, (a, b) in zip(axes.flat, pairs):
        for thrower, fs in feats_by.items():
            for outcome, col in colours.items():
                sel = [f for f in fs if f.outcome == outcome]
                if sel:
                    ax.scatter([getattr(f, a) for f in sel], [getattr(f, b) for f in sel], c=col,
                               marker=markers.get(thrower, "s"), label=f"{thrower} {outcome}", alpha=0.7, s=25)
        ax.set_xlabel(a)
        ax.set_ylabel(b)
        ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=7)
    fig.suptitle("SQP, credible sim, seed 0: contact features (o slow, ^ mechanical)")
    fig.tight_layout()
    path = out_dir / "contact_features.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    paths.append(str(path))
    return paths


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--trials", type=int, default=50)
    ap.add_argument("--sections", default="probe,traces,overrides", help="comma list: probe, traces, overrides")
    ap.add_argument("--only", default="", help="run only the override whose label or override text contains this")
    ap.add_argument("--probe-override", action="append", default=[],
                    help="also probe with these space-separated overrides (repeatable), e.g. controller.command_lead_s=0.04")
    ap.add_argument("--throwers", default=",".join(THROWERS))
    ap.add_argument("--out", default=str(ROOT / "benchmarks/results/slow_diagnosis.json"))
    ap.add_argument("--figures", default="/work/runs/g")
    ap.add_argument("--no-figures", action="store_true")
    args = ap.parse_args(argv)
    if args.trials < 1:
        ap.error(f"--trials must be >= 1, got {args.trials}")
    sections = set(args.sections.split(","))
    throwers = [t for t in args.throwers.split(",") if t]
    out_path = Path(args.out)
    result: dict = json.loads(out_path.read_text()) if out_path.is_file() else {}
    command = "python benchmarks/slow_diagnosis.py " + " ".join(argv if argv is not None else sys.argv[1:])
    result.update({"study": STUDY, "seed": 0, "trials": args.trials})
    result.setdefault("runs", []).append({"command": command, "git_commit": git_commit(),
                                          "started_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())})
    if "probe" in sections:
        feats_by = {}
        result["probe"] = {}
        for thrower in throwers:
            for extra in ([], *(o.split() for o in args.probe_override)):
                t0 = time.perf_counter()
                records, feats = run_condition(thrower, extra, args.trials)
                key = " ".join([thrower, *extra])
                if not extra:
                    feats_by[thrower] = feats
                rates = rate_row(records)
                result["probe"][key] = {"rate": rates, "by_outcome": summarise_features(feats),
                                        "auc_bounce_vs_caught": separation(feats),
                                        "trials": [asdict(f) for f in feats]}
                print(f"probe {key}: {rates['caught']}/{rates['n']} {rates['outcomes']} "
                      f"({time.perf_counter() - t0:.0f} s)", flush=True)
        if not args.no_figures:
            result["figures"] = figures(feats_by, Path(args.figures))
    if "traces" in sections and not args.no_figures:
        cases = [("baseline", "slow", 1, []), ("baseline", "slow", 2, []),
                 ("command_lead 40 ms", "slow", 2, ["controller.command_lead_s=0.04"])]
        result.setdefault("figures", []).append(trace_figure(cases, Path(args.figures) / "slow_trial_traces.png"))
    if "overrides" in sections:
        table = result.setdefault("overrides", {})
        for label, extra in OVERRIDES:
            if args.only and args.only not in label and not any(args.only in e for e in extra):
                continue
            row = {"overrides": extra}
            for thrower in throwers:
                t0 = time.perf_counter()
                records, feats = run_condition(thrower, extra, args.trials)
                row[thrower] = rate_row(records)
                row[thrower]["median_rebound_normal_mps"] = float(np.nanmedian([f.rebound_normal_mps for f in feats]))
                print(f"{label:50s} {thrower:10s} {row[thrower]['caught']}/{row[thrower]['n']} "
                      f"{row[thrower]['outcomes']} ({time.perf_counter() - t0:.0f} s)", flush=True)
            table[label] = row
    out_path.parent.mkdir(parents=True, exist_ok=True)
    out_path.write_text(json.dumps(result, indent=1, default=float) + "\n")
    print(f"wrote {out_path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
