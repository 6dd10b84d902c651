"""Rollouts of candidates over worker pools, and the throws they run on.

Pools (``workers`` / ``n_workers`` of the run's config):

* :class:`InlinePool` (``n_workers=0``): in this process;
* :class:`LocalPool`: a ``spawn`` process pool, one world per worker (PyBullet client, robot,
  backend, predictor, the bound tunable) built once in the worker initialiser;
* :class:`RayPool` (``workers=ray``, optional ``pip install -e .[ray]``): one actor per worker;
  ``ray_address`` joins an existing cluster (``ray.init(address=...)``), empty starts a local
  one. Tasks are scheduled dynamically — each idle actor takes the next task, so a slow episode
  does not hold a queue behind it — and results come back in task order.

Every task is ``(x, throws)``: the natural parameter values of one candidate and its throws;
the answer is one :class:`~harness.tune.tunable.Rollout` per throw. A crashed episode is a NaN
objective (strategies rank it last / prune it), never fatal.

Throws: the training throws of iteration ``it`` come from ledger trials ``[it B, (it + 1) B)``
of ``(seed, thrower)``, ``B = 4 m k`` (``k`` candidates, ``m`` throws each: room for
unreachable rows). With common random numbers the candidates of one CRN group of the
:class:`~harness.tune.strategies.Proposal` get the same rows (same release, same perception
noise, same pocket restitution); without, each candidate gets its own.
"""

from __future__ import annotations

import math
import os
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np

from harness.config import ConfigError
from harness.tune.tunable import Rollout

WORKERS = ("local", "ray")


class PoolError(ConfigError):
    """A worker pool that cannot start (names the config key)."""


@dataclass(frozen=True)
class WorkerSpec:
    """Everything a worker needs to build its world once (picklable)."""

    backend_target: str
    backend_cfg: Any
    ball: Any
    predictor_model: str
    loop: Any
    tunable: Any  # harness.tune.tunable.Tunable
    objective: Callable  # objective(trace, robot) -> float (picklable)


_W: dict[str, Any] = {}


def init_worker(spec: WorkerSpec) -> None:
    """Build this process's world (called once per worker, or once in-process)."""
    os.environ.setdefault("JAX_PLATFORMS", "cpu")
    from hydra.utils import get_class

    from harness.ball import Predictor
    from harness.robot import load_robot

    close_worker()
    robot = load_robot()
    predictor = Predictor(model=spec.predictor_model, ball=spec.ball)
    _W.update(
        spec=spec,
        robot=robot,
        backend=get_class(spec.backend_target)(cfg=spec.backend_cfg, ball=spec.ball, robot=robot),
        factory=spec.tunable.bind(robot, predictor),
    )


def close_worker() -> None:
    if "factory" in _W:
        _W.pop("factory").close()
    if "backend" in _W:
        _W.pop("backend").close()


def rollouts(x: np.ndarray, throws: list) -> list[Rollout]:
    """One Rollout per throw for the candidate ``x`` (in a worker, or in-process)."""
    from harness.loop import run_episode
    from harness.metrics import detect_catch
    from harness.rewards import closest_distance

    spec: WorkerSpec = _W["spec"]
    out: list[Rollout] = []
    try:
        ctrl = _W["factory"].controller(np.asarray(x))
    except Exception as exc:  # noqa: BLE001 - a candidate that cannot even be built scores NaN
        return [Rollout(math.nan, False, math.nan, f"build: {type(exc).__name__}: {exc}"[:300]) for _ in throws]
    for throw in throws:
        try:
            episode = run_episode(ctrl, _W["backend"], throw, _W["robot"].fk, spec.loop)
            trace = episode.trace
            if episode.error:
                out.append(Rollout(math.nan, False, math.nan, episode.error[:300]))
                continue
            caught = bool(detect_catch(trace, source=spec.loop.catch_source).caught)
            out.append(Rollout(float(spec.objective(trace, _W["robot"])), caught, closest_distance(trace)))
        except Exception as exc:  # noqa: BLE001 - a crashed rollout is NaN (pruned), never fatal
            out.append(Rollout(math.nan, False, math.nan, f"{type(exc).__name__}: {exc}"[:300]))
    return out


class InlinePool:
    def __init__(self, spec: WorkerSpec):
        init_worker(spec)

    def map(self, tasks: list[tuple]) -> list[list[Rollout]]:
        return [rollouts(*t) for t in tasks]

    def close(self) -> None:
        close_worker()


class LocalPool:
    """A spawn process pool; each worker builds its world once (:func:`init_worker`)."""

    def __init__(self, spec: WorkerSpec, n: int):
        import multiprocessing as mp

        self._ex = ProcessPoolExecutor(max_workers=n, mp_context=mp.get_context("spawn"),
                                       initializer=init_worker, initargs=(spec,))

    def map(self, tasks: list[tuple]) -> list[list[Rollout]]:
        return list(self._ex.map(rollouts, *zip(*tasks))) if tasks else []

    def close(self) -> None:
        self._ex.shutdown(wait=True, cancel_futures=True)


class RayPool:
    """Ray actors, one world each; dynamic scheduling (``workers=ray``)."""

    def __init__(self, spec: WorkerSpec, n: int, address: str = "", key: str = "train"):
        try:
            import ray
        except ImportError:
            raise PoolError(f"{key}.workers=ray needs the optional dependency: pip install -e .[ray]") from None
        self._ray = ray
        if not ray.is_initialized():
            if address:
                ray.init(address=address, log_to_driver=False)
            else:
                ray.init(num_cpus=max(n, 1), include_dashboard=False, log_to_driver=False)

        @ray.remote
        class Worker:
            def __init__(self, spec):
                init_worker(spec)

            def run(self, x, throws):
                return rollouts(x, throws)

        self._actors = [Worker.remote(spec) for _ in range(max(n, 1))]

    def map(self, tasks: list[tuple]) -> list[list[Rollout]]:
        ray = self._ray
        results: list = [None] * len(tasks)
        queue = list(enumerate(tasks))[::-1]
        running: dict = {}
        idle = list(self._actors)
        while queue or running:
            while queue and idle:
                i, task = queue.pop()
                actor = idle.pop()
                running[actor.run.remote(*task)] = (i, actor)
            done, _ = ray.wait(list(running), num_returns=1)
            i, actor = running.pop(done[0])
            results[i] = ray.get(done[0])
            idle.append(actor)
        return results

    def close(self) -> None:
        for a in self._actors:
            self._ray.kill(a)


def make_pool(workers: str, n_workers: int, spec: WorkerSpec, ray_address: str = "", key: str = "train"):
    """The pool of a run's ``workers`` / ``n_workers`` (``key`` names them in errors)."""
    if workers == "ray":
        return RayPool(spec, n_workers, ray_address, key)
    if n_workers == 0:
        return InlinePool(spec)
    return LocalPool(spec, n_workers)


# ----------------------------------------------------------------------------- throws


def reachable_throws(thrower, seed: int, start: int, n: int, workspace, ball) -> list:
    """The first ``n`` reachable throws of the ledger ``(seed, thrower)`` from trial ``start``."""
    from harness.throws import make_ledger

    out: list = []
    k = start
    while len(out) < n:
        m = max(2 * (n - len(out)), 8)
        out += [t for t in make_ledger(thrower, seed, m, workspace, ball, start=k) if t.reachable]
        k += m
    return out[:n]


def candidate_throws(groups: np.ndarray, it: int, seed: int, throws_per_candidate: int, crn: bool,
                     thrower, workspace, ball) -> list[list]:
    """One list of ``throws_per_candidate`` throws per candidate of iteration ``it`` (see the
    module docstring): with ``crn`` the candidates of a group share rows."""
    groups = np.asarray(groups, int)
    k, m = len(groups), throws_per_candidate
    slot = groups if crn else np.arange(k)
    need = (int(slot.max()) + 1) * m
    rows = reachable_throws(thrower, seed, it * 4 * k * m, need, workspace, ball)
    return [rows[s * m:(s + 1) * m] for s in slot]


def chunked(items: list, n_chunks: int) -> list[list]:
    """``items`` dealt round-robin into at most ``n_chunks`` non-empty chunks."""
    return [c for c in (items[i::n_chunks] for i in range(n_chunks)) if c]
