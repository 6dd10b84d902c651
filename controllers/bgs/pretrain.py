"""Batched JAX pre-training of the BGS policy in a kinematic model of the catching task.

Why: one PyBullet episode costs 40–300 ms of CPU (a 2-core machine shared with others), so the
blackbox optimiser's hundreds of thousands of rollouts cannot all run in PyBullet. This module
runs *the same policy* (:func:`controllers.bgs.policy.apply`, same θ layout, same normaliser,
same observation assembly as :class:`~controllers.bgs.controller.BGSController`) in a model that
``jax.vmap`` batches over throws and over the antithetic perturbations: thousands of episodes per
second on one CPU core. The pre-trained θ is then trained further and evaluated in PyBullet
(``python -m harness.train ... train.init_checkpoint=...``); nothing here is evaluated as a
result.

The model (one 75 Hz tick = one ``lax.scan`` step; tick 0 is the t = 0 observation, as in
:func:`harness.loop.run_episode`):

* **robot** — kinematic. The policy's q̇ is clipped, acceleration-limited and integrated into
  q_cmd exactly as ``harness.limits.integrate_velocity`` does; the measured joints follow the command
  through a first-order lag ``q ← q + track_alpha (q_cmd − q)`` per tick (``track_alpha=1``:
  exact tracking; PyBullet's PD at the default gains lags about a tick, see
  ``tests/test_train.py``). Head pose = the URDF chain (``RobotModel.head_pose_scalars``
  with ``jax.numpy``), the same code as ``RobotModel.fk``.
* **ball** — the true flight of each ledger throw (gravity + drag + Magnus, RK4 at 600 Hz with
  :func:`harness.ball.rk4_step`, batched in numpy once), sampled on the tick grid.
* **perception** — no track before ``first_estimate_s`` (the policy then sees the normalised
  zero image, as the controller does with ``obs.ball is None``); afterwards an estimate stamped
  ``latency_s`` ago = truth + a per-episode Gaussian bias (``est_bias_pos_m`` / ``_vel_mps``)
  + per-tick noise; the **ballistic** predictor (the controller's default ``predictor.model``)
  turns it into the ball image at ``t + arch.pred_offsets_s``.
* **reward** (smooth, to the pocket rather than to the head origin): with the ball in head
  coordinates ``l = Rᵀ (b − p)`` and the pocket centre ``c = (0, pocket_depth_m, 0)``, a
  soft-min over ticks of ``|l − c|`` gives the position terms (a broad and a sharp exponential),
  the soft-argmin weights give the orientation term ``(1 + cos(head y, ball velocity)) / 2``
  (times a proximity gate), and a jerk term penalises the commanded velocity's second
  difference beyond ``jerk_max`` (the same relative-excess form as the sim reward).

Optimisers: ``method="es"`` runs :class:`controllers.bgs.optimizer.BGS` (antithetic orthogonal
top-k, the paper's optimiser) with common random numbers (both signs of a direction see the same
throws); ``method="grad"`` differentiates the same model (Adam on ∇J) — an option the kinematic
model allows, not used by the paper.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass
from functools import partial
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from controllers.bgs import normaliser as nz
from controllers.bgs.policy import PolicyArch, apply, params_from_flat, unraveler
from harness.ball import GRAVITY, BallParams, rk4_step
from harness.limits import JointLimits
from harness.protocols import CONTROL_PERIOD_S

METHODS = ("es", "grad")


@dataclass(frozen=True)
class PretrainConfig:
    """Kinematic pre-training model and schedule (``train.pretrain.*`` in conf/train.yaml)."""

    method: str = "es"  # "es" (BGS in the model) | "grad" (Adam on the model's gradient)
    iterations: int = 300
    throws_per_direction: int = 8  # ES: throws per antithetic pair (common random numbers)
    batch_throws: int = 64  # grad: throws per gradient step
    grad_step_size: float = 3e-3
    n_throws: int = 2048  # ledger size of the pre-training throws
    seed: int = 5000  # ledger seed (disjoint from training 1000+ and evaluation seeds)
    time_limit_s: float = 1.2
    track_alpha: float = 1.0  # first-order joint tracking per tick (1 = exact)
    latency_s: float = 0.006
    first_estimate_s: float = 0.04
    est_bias_pos_m: float = 0.01
    est_bias_vel_mps: float = 0.05
    est_noise_pos_m: float = 0.003
    est_noise_vel_mps: float = 0.03
    pocket_depth_m: float = 0.03
    softmin_temp_m: float = 0.01
    w_pos_broad: float = 1.0
    pos_broad_scale_m: float = 0.3
    w_pos_sharp: float = 1.0
    pos_sharp_scale_m: float = 0.04
    w_orientation: float = 1.0
    w_jerk: float = 0.5
    jerk_scale: float = 0.05
    eval_every: int = 25

    def validate(self) -> None:
        if self.method not in METHODS:
            raise ValueError(f"train.pretrain.method must be one of {METHODS}, got {self.method!r}")
        for name in ("iterations", "throws_per_direction", "batch_throws", "n_throws"):
            lo = 0 if name == "iterations" else 1
            if getattr(self, name) < lo:
                raise ValueError(f"train.pretrain.{name} must be >= {lo}, got {getattr(self, name)}")
        if not 0.0 < self.track_alpha <= 1.0:
            raise ValueError(f"train.pretrain.track_alpha must be in (0, 1], got {self.track_alpha}")
        if not 0.1 <= self.time_limit_s <= 5.0:
            raise ValueError(f"train.pretrain.time_limit_s must be in [0.1, 5], got {self.time_limit_s}")


# ----------------------------------------------------------------------------- kinematics


def make_fk(robot):
    """jnp FK q (7,) -> (p (3,), R (3, 3) columns = head x, y, z), the URDF chain of ``robot``."""

    def fk(q):
        pose = robot.head_pose_scalars([q[i] for i in range(7)], jnp)
        P = jnp.stack([jnp.asarray(x, q.dtype) * jnp.ones((), q.dtype) for x in pose.position])
        R = jnp.stack([jnp.stack([jnp.asarray(x, q.dtype) * jnp.ones((), q.dtype) for x in c]) for c in pose.columns], axis=1)
        return P, R

    return fk


# ----------------------------------------------------------------------------- ball truth


def ball_truth(throws, ball: BallParams, n_ticks: int, substeps: int = 8) -> tuple[np.ndarray, np.ndarray]:
    """(N, n_ticks, 3) true position and velocity of each throw at t = k·dt, k = 0..n_ticks-1."""
    p = np.array([t.release_pos for t in throws], dtype=float)
    v = np.array([t.release_vel for t in throws], dtype=float)
    w = np.array([t.spin for t in throws], dtype=float)
    h = CONTROL_PERIOD_S / substeps
    P = np.empty((len(throws), n_ticks, 3))
    V = np.empty_like(P)
    for k in range(n_ticks):
        P[:, k], V[:, k] = p, v
        for _ in range(substeps):
            p, v = rk4_step(p, v, w, h, ball)
    return P, V


def default_normaliser(robot, arch: PolicyArch, ball_p: np.ndarray, ball_v: np.ndarray,
                       first_estimate_s: float = 0.04) -> nz.Normaliser:
    """Fixed input statistics: joints around home (std: a plausible catching range), ball image
    statistics of the ballistic predictions over the given true flights (ticks with a track)."""
    n = 1e6
    j_mean = np.asarray(robot.home, dtype=float)
    j_std = np.array([0.3, 0.4, 0.3, 0.3, 0.5, 0.4, 0.5])
    joints = nz.RunningStats(np.full(7, n), j_mean, j_std**2 * n)
    k0 = int(math.ceil(first_estimate_s / CONTROL_PERIOD_S))
    P = ball_p[:, k0:].reshape(-1, 3)
    V = ball_v[:, k0:].reshape(-1, 3)
    off = arch.pred_offsets_s[None, :, None]
    pp = P[:, None, :] + V[:, None, :] * off + 0.5 * GRAVITY * off**2
    vv = V[:, None, :] + GRAVITY * off
    rows = np.concatenate([pp, vv], axis=-1).reshape(-1, 6)
    ball = nz.stats_from_batch(rows)
    return nz.Normaliser(joints, ball)


# ----------------------------------------------------------------------------- rollout


@dataclass(frozen=True)
class Model:
    """Everything static of the kinematic rollout (hashable: used as a jit static argument)."""

    arch: PolicyArch
    cfg: PretrainConfig
    fk: Any
    n_ticks: int
    q_min: tuple
    q_max: tuple
    qd_max: tuple
    qdd_max: tuple
    jerk_max: tuple
    home: tuple
    norm: tuple  # (mean_j, std_j, mean_b, std_b) as tuples

    def __hash__(self) -> int:
        return id(self)

    def __eq__(self, other) -> bool:
        return self is other


def make_model(robot, arch: PolicyArch, cfg: PretrainConfig, normaliser: nz.Normaliser) -> Model:
    unraveler(arch)  # build the (cached) unravel outside any jit trace: it draws with numpy
    lim = JointLimits.from_robot(robot)
    mj, sj = nz.stats_mean_std(normaliser.joints)
    mb, sb = nz.stats_mean_std(normaliser.ball)
    n_ticks = int(round(cfg.time_limit_s / CONTROL_PERIOD_S)) + 1
    tup = lambda a: tuple(float(x) for x in np.asarray(a).ravel())
    return Model(arch, cfg, make_fk(robot), n_ticks, tup(lim.q_min), tup(lim.q_max), tup(lim.qd_max),
                 tup(lim.qdd_max), tup(lim.jerk_max), tup(robot.home), (tup(mj), tup(sj), tup(mb), tup(sb)))


def rollout(model: Model, theta, ball_p, ball_v, key):
    """One episode. ball_p/ball_v (n_ticks, 3) truth; returns per-tick dict of arrays (n_ticks, ...).

    Row k is the state after the command of tick k-1 (row 0: t = 0, robot at home), like the
    trace of :func:`harness.loop.run_episode`.
    """
    arch, cfg = model.arch, model.cfg
    params = params_from_flat(theta, arch)
    f32 = jnp.float32
    q_min, q_max = jnp.array(model.q_min, f32), jnp.array(model.q_max, f32)
    qd_max, dv = jnp.array(model.qd_max, f32), jnp.array(model.qdd_max, f32) * CONTROL_PERIOD_S
    qd_out = qd_max * arch.qd_scale
    mj, sj, mb, sb = (jnp.array(x, f32) for x in model.norm)
    home = jnp.array(model.home, f32)
    offsets = jnp.asarray(arch.pred_offsets_s, f32)
    g = jnp.asarray(GRAVITY, f32)
    dt = CONTROL_PERIOD_S
    k_bias, k_noise = jax.random.split(key)
    bias = jax.random.normal(k_bias, (6,)) * jnp.array([cfg.est_bias_pos_m] * 3 + [cfg.est_bias_vel_mps] * 3, f32)
    noise = jax.random.normal(k_noise, (model.n_ticks, 6)) * jnp.array(
        [cfg.est_noise_pos_m] * 3 + [cfg.est_noise_vel_mps] * 3, f32)
    lat_ticks = cfg.latency_s
    ball_p = ball_p.astype(f32)
    ball_v = ball_v.astype(f32)

    def step(carry, k):
        hist, q_cmd, qd_cmd, q = carry
        t = k * dt
        hist = jnp.concatenate([hist[1:], q[None]], axis=0)
        hist_n = jnp.clip((hist - mj) / sj, -arch.obs_clip, arch.obs_clip)
        # estimate stamped latency ago: truth extrapolated back (as the backend's capture does)
        pe = ball_p[k] - ball_v[k] * lat_ticks + bias[:3] + noise[k, :3]
        ve = ball_v[k] + bias[3:] + noise[k, 3:]
        rel = (t + offsets - (t - lat_ticks))[:, None]
        rows = jnp.concatenate([pe + ve * rel + 0.5 * g * rel**2, ve + g * rel], axis=1)
        ball_n = jnp.clip((rows - mb) / sb, -arch.obs_clip, arch.obs_clip)
        ball_n = jnp.where(t + 1e-9 >= cfg.first_estimate_s, ball_n, jnp.zeros_like(ball_n))
        qd_des = apply(params, hist_n, ball_n, qd_out)
        qd = jnp.clip(qd_des, -qd_max, qd_max)
        qd = jnp.clip(qd, qd_cmd - dv, qd_cmd + dv)
        q_new = jnp.clip(q_cmd + qd * dt, q_min, q_max)
        qd_new = (q_new - q_cmd) / dt
        q_next = q + cfg.track_alpha * (q_new - q)
        return (hist, q_new, qd_new, q_next), (q_new, qd_new, q_next)

    carry0 = (jnp.tile(home, (arch.n_hist, 1)), home, jnp.zeros(7, f32), home)
    _, (q_cmd, qd_cmd, q_meas) = jax.lax.scan(step, carry0, jnp.arange(model.n_ticks - 1))
    q_cmd = jnp.concatenate([home[None], q_cmd], axis=0)
    qd_cmd = jnp.concatenate([jnp.zeros((1, 7), f32), qd_cmd], axis=0)
    q_meas = jnp.concatenate([home[None], q_meas], axis=0)
    head_p, head_r = jax.vmap(model.fk)(q_meas)
    return {"q_cmd": q_cmd, "qd_cmd": qd_cmd, "q": q_meas, "head_pos": head_p, "head_rot": head_r,
            "ball_pos": ball_p, "ball_vel": ball_v}


def episode_score(model: Model, ep: dict) -> jax.Array:
    """The smooth pre-training reward of one episode (see the module docstring)."""
    cfg = model.cfg
    local = jnp.einsum("tij,ti->tj", ep["head_rot"], ep["ball_pos"] - ep["head_pos"])
    c = jnp.array([0.0, cfg.pocket_depth_m, 0.0])
    d = jnp.linalg.norm(local - c, axis=1)
    tau = cfg.softmin_temp_m
    d_soft = -tau * jax.nn.logsumexp(-d / tau)
    w = jax.nn.softmax(-d / tau)
    v = ep["ball_vel"]
    vhat = v / (jnp.linalg.norm(v, axis=1, keepdims=True) + 1e-9)
    cos = jnp.sum(ep["head_rot"][:, :, 1] * vhat, axis=1)
    ori = jnp.sum(w * 0.5 * (1.0 + cos)) * jnp.exp(-d_soft / 0.1)
    qd = ep["qd_cmd"]
    jerk = jnp.diff(qd, n=2, axis=0) / CONTROL_PERIOD_S**2
    excess = jnp.maximum(jnp.abs(jerk) - jnp.array(model.jerk_max), 0.0) / jnp.array(model.jerk_max)
    r_jerk = jnp.exp(-excess.sum() * CONTROL_PERIOD_S / cfg.jerk_scale)
    return (cfg.w_pos_broad * jnp.exp(-d_soft / cfg.pos_broad_scale_m)
            + cfg.w_pos_sharp * jnp.exp(-d_soft / cfg.pos_sharp_scale_m)
            + cfg.w_orientation * ori + cfg.w_jerk * r_jerk)


def episode_catch_proxy(model: Model, ep: dict) -> jax.Array:
    """1.0 if the ball centre passes within 4 cm of the pocket centre with cos > 0.7 (diagnostic)."""
    local = jnp.einsum("tij,ti->tj", ep["head_rot"], ep["ball_pos"] - ep["head_pos"])
    d = jnp.linalg.norm(local - jnp.array([0.0, model.cfg.pocket_depth_m, 0.0]), axis=1)
    i = jnp.argmin(d)
    v = ep["ball_vel"][i]
    cos = ep["head_rot"][i, :, 1] @ (v / (jnp.linalg.norm(v) + 1e-9))
    return ((d[i] < 0.04) & (cos > 0.7)).astype(jnp.float32)


@partial(jax.jit, static_argnums=0)
def score_batch(model: Model, thetas, ball_p, ball_v, keys):
    """thetas (C, d) x throws (M, T, 3) -> (C, M) scores and catch proxies; same throws for all C."""
    def one(theta, bp, bv, k):
        ep = rollout(model, theta, bp, bv, k)
        return episode_score(model, ep), episode_catch_proxy(model, ep)

    per_theta = jax.vmap(one, in_axes=(None, 0, 0, 0))
    return jax.vmap(per_theta, in_axes=(0, None, None, None))(thetas, ball_p, ball_v, keys)


@partial(jax.jit, static_argnums=0)
def _grad_step(model: Model, theta, ball_p, ball_v, keys):
    def loss(th):
        s, _ = jax.vmap(lambda bp, bv, k: (episode_score(model, rollout(model, th, bp, bv, k)), 0))(ball_p, ball_v, keys)
        return -jnp.mean(s)

    return jax.value_and_grad(loss)(theta)


# ----------------------------------------------------------------------------- training


def pretrain(robot, arch: PolicyArch, cfg: PretrainConfig, bgs_cfg, throws, ball: BallParams,
             theta0: np.ndarray, normaliser: nz.Normaliser | None = None, log=print,
             eval_throws=None) -> tuple[np.ndarray, nz.Normaliser, list[dict]]:
    """Pre-train θ in the kinematic model; returns (θ, the fixed normaliser, log rows)."""
    from controllers.bgs.optimizer import BGS

    cfg.validate()
    n_ticks = int(round(cfg.time_limit_s / CONTROL_PERIOD_S)) + 1
    bp, bv = ball_truth(throws, ball, n_ticks)
    if normaliser is None:
        normaliser = default_normaliser(robot, arch, bp, bv, cfg.first_estimate_s)
    model = make_model(robot, arch, cfg, normaliser)
    if eval_throws is not None:
        ebp, ebv = ball_truth(eval_throws, ball, n_ticks)
    else:
        ebp, ebv = bp[:256], bv[:256]
    ebp, ebv = jnp.asarray(ebp, jnp.float32), jnp.asarray(ebv, jnp.float32)
    ekeys = jax.random.split(jax.random.PRNGKey(cfg.seed + 1), ebp.shape[0])
    bp, bv = jnp.asarray(bp, jnp.float32), jnp.asarray(bv, jnp.float32)
    rng = np.random.default_rng(cfg.seed)
    key = jax.random.PRNGKey(cfg.seed)
    rows: list[dict] = []
    theta = jnp.asarray(theta0, jnp.float32)
    t0 = time.perf_counter()
    episodes = 0

    def evaluate(th):
        s, c = score_batch(model, th[None], ebp, ebv, ekeys)
        return float(s.mean()), float(c.mean())

    if cfg.method == "es":
        opt = BGS(dataclasses.replace(bgs_cfg, seed=cfg.seed))
        state = opt.init(theta)
        for it in range(cfg.iterations):
            idx = rng.choice(bp.shape[0], cfg.throws_per_direction, replace=False)
            keys = jax.random.split(jax.random.fold_in(key, it), len(idx))
            deltas = opt.ask(state)
            plus, minus = opt.candidates(state, deltas)
            n = plus.shape[0]
            s, _ = score_batch(model, jnp.concatenate([plus, minus]), bp[idx], bv[idx], keys)
            r = s.mean(axis=1)
            state = opt.tell(state, deltas, r[:n], r[n:])
            episodes += 2 * n * len(idx)
            if it % cfg.eval_every == 0 or it == cfg.iterations - 1:
                es, ec = evaluate(state.theta)
                row = dict(iteration=it, episodes=episodes, wall_s=time.perf_counter() - t0,
                           mean_reward=float(r.mean()), eval_score=es, eval_catch_proxy=ec)
                rows.append(row)
                log(row)
        theta = state.theta
    else:
        m = jnp.zeros_like(theta)
        v = jnp.zeros_like(theta)
        b1, b2 = 0.9, 0.999
        for it in range(cfg.iterations):
            idx = rng.choice(bp.shape[0], cfg.batch_throws, replace=False)
            keys = jax.random.split(jax.random.fold_in(key, it), len(idx))
            loss, gr = _grad_step(model, theta, bp[idx], bv[idx], keys)
            gr = jnp.where(jnp.isfinite(gr), gr, 0.0)
            m = b1 * m + (1 - b1) * gr
            v = b2 * v + (1 - b2) * gr * gr
            mh = m / (1 - b1 ** (it + 1))
            vh = v / (1 - b2 ** (it + 1))
            theta = theta - cfg.grad_step_size * mh / (jnp.sqrt(vh) + 1e-8)
            episodes += len(idx)
            if it % cfg.eval_every == 0 or it == cfg.iterations - 1:
                es, ec = evaluate(theta)
                row = dict(iteration=it, episodes=episodes, wall_s=time.perf_counter() - t0,
                           mean_reward=-float(loss), eval_score=es, eval_catch_proxy=ec)
                rows.append(row)
                log(row)
    return np.asarray(theta, np.float32), normaliser, rows
