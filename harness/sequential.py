"""Anytime-valid confidence sequences for catch rates, and the sequential stopping rules built
on them (``stop.halfwidth``, ``stop.paired``).

A *confidence sequence* (CS) ``C_1, C_2, ...`` for a rate p satisfies
P(p in C_n for every n >= 1) >= 1 - alpha, so it may be looked at after every trial and a run
stopped at any data-dependent time without losing its coverage (a fixed-n Clopper–Pearson
interval looked at after every trial misses far more often than alpha).

The CS here is a beta-binomial mixture (Robbins 1970; Howard, Ramdas, McAuliffe & Sekhon 2021,
"Time-uniform, nonparametric, nonasymptotic confidence sequences"): after n Bernoulli(p) trials
with s successes and f = n - s failures, mixing the likelihood ratio L(q) / L(p) over a
Beta(c p, c (1 - p)) density of q (centred on the tested p; c is its weight in pseudo-trials)
gives a nonnegative martingale with mean 1 under p,

    M_n(p) = B(c p + s, c (1 - p) + f) / (B(c p, c (1 - p)) p^s (1 - p)^f),

and Ville's inequality P(exists n: M_n(p) >= 1/alpha) <= alpha makes
``C_n = {p : M_n(p) < 1/alpha}`` a CS. M_n(s/n) <= 1 (a mixture of likelihoods never beats the
maximum), so C_n is never empty. Its bounds are found on a grid refined near 0 and 1 and then
by root finding at the outermost crossings, so [lower, upper] contains C_n (it is one interval
in every case checked). c = 10 is tuned for runs of about 100-1000 trials: at n = 265 and
p = 0.8 the CS half-width is 0.076 (fixed-n Clopper–Pearson: 0.050); near p = 1 the centred
mixture spends its alpha on the one side that matters (200 of 200 caught: lower bound 0.982).

Paired comparison of controllers A and B on the same throws (McNemar's setting): of n pairs,
``a_only`` were caught by A alone and ``b_only`` by B alone. Given that a pair is discordant it
is A-only with probability theta; equal catch rates mean theta = 1/2, and the rate difference
is delta = p_A - p_B = pi (2 theta - 1) with pi = P(discordant). A CS for theta over the
discordant pairs (concordant pairs leave the martingale unchanged, so it stays anytime-valid
in the time of all pairs) decides the sign once it excludes 1/2. With an equivalence margin,
CSs for pi and theta at alpha/2 each bound delta at every n simultaneously (probability
>= 1 - alpha), and both decisions are read from that one statement.

Everything is a pure function of counts, apart from :class:`SequentialStop`, a small state
object the run loop feeds one record at a time. Wiring it into a run (``stop.*`` config group,
schema :class:`StopConfig`; a run-size key like ``trials``, so not part of the config hash)::

    reference = outcomes_by_trial(read_trials(cfg.paired)) if cfg.paired else None
    stopper = SequentialStop(cfg, reference)
    stopper.extend(zip(done.trial, done.caught, reachable_mask(done)))   # a resumed run's trials
    for throw in todo:
        if stopper.decision().stop:
            break
        record = run_trial(...)
        decision = stopper.add(record.trial, record.caught, counted=record.outcome != "unreachable")
        if decision.stop:
            log.info(decision.message)
            break
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field

import numpy as np
import pandas as pd
from scipy.optimize import brentq
from scipy.special import betaln, xlog1py, xlogy

from harness.stats import reachable_mask

__all__ = [
    "RateSequence",
    "PairedSequence",
    "StopConfig",
    "StopDecision",
    "SequentialStop",
    "log_mixture_martingale",
    "rate_sequence",
    "paired_sequence",
    "stop_decision",
    "outcomes_by_trial",
]

# --------------------------------------------------------------------------------------------
# Confidence sequence for one rate
# --------------------------------------------------------------------------------------------


def _check_counts(successes: int, n: int) -> tuple[int, int]:
    for name, v in (("successes", successes), ("n", n)):
        if isinstance(v, bool) or not float(v).is_integer() or v < 0:
            raise ValueError(f"{name} must be a non-negative integer count, got {v!r}")
    successes, n = int(successes), int(n)
    if successes > n:
        raise ValueError(f"need successes <= n, got successes={successes}, n={n}")
    return successes, n


def _check_alpha_concentration(alpha: float, concentration: float) -> None:
    if not 0.0 < alpha < 1.0:
        raise ValueError(f"alpha must be in (0, 1), got {alpha}")
    if not (concentration > 0.0 and math.isfinite(concentration)):
        raise ValueError(f"concentration must be a finite float > 0, got {concentration}")


DEFAULT_CONCENTRATION = 10.0  # c of the Beta(c p, c (1 - p)) mixture (module docstring)


def log_mixture_martingale(p, successes, n, concentration: float = DEFAULT_CONCENTRATION) -> np.ndarray:
    """log M_n(p) of the centred beta-binomial mixture (module docstring); broadcasts over
    arrays of p (in (0, 1)), successes and n. p is outside the CS where this is >= log(1/alpha)."""
    p, s, n = np.asarray(p, float), np.asarray(successes, float), np.asarray(n, float)
    f = n - s
    a, b = concentration * p, concentration * (1.0 - p)
    return betaln(a + s, b + f) - betaln(a, b) - xlogy(s, p) - xlog1py(f, -p)


_EDGE_STEPS = np.geomspace(1e-12, 0.01, 300)
_GRID = np.unique(np.concatenate([_EDGE_STEPS, np.linspace(0.01, 0.99, 1961), 1.0 - _EDGE_STEPS]))


@dataclass(frozen=True)
class RateSequence:
    """The CS of a rate after ``n`` trials with ``successes``: ``lower <= p <= upper`` at this and
    every other n, jointly, with probability >= 1 - alpha."""

    successes: int
    n: int
    alpha: float
    lower: float
    upper: float

    @property
    def estimate(self) -> float:
        """successes / n (nan before the first trial)."""
        return self.successes / self.n if self.n else math.nan

    @property
    def halfwidth(self) -> float:
        return (self.upper - self.lower) / 2.0


def rate_sequence(successes: int, n: int, alpha: float = 0.05,
                  concentration: float = DEFAULT_CONCENTRATION) -> RateSequence:
    """The CS after ``n`` trials with ``successes`` (module docstring). ``n = 0`` gives [0, 1]."""
    s, n = _check_counts(successes, n)
    _check_alpha_concentration(alpha, concentration)
    if n == 0:
        return RateSequence(0, 0, alpha, 0.0, 1.0)
    threshold = math.log(1.0 / alpha)

    def excess(p: float) -> float:
        return float(log_mixture_martingale(p, s, n, concentration)) - threshold

    mode = min(max(s / n, _GRID[0]), _GRID[-1])  # M_n(s/n) <= 1: inside, so the set is found
    grid = np.insert(_GRID, int(np.searchsorted(_GRID, mode)), mode)
    inside = np.flatnonzero(log_mixture_martingale(grid, s, n, concentration) < threshold)
    first, last = int(inside[0]), int(inside[-1])
    lower = 0.0 if first == 0 else brentq(excess, grid[first - 1], grid[first], xtol=1e-13)
    upper = 1.0 if last == grid.size - 1 else brentq(excess, grid[last], grid[last + 1], xtol=1e-13)
    return RateSequence(s, n, alpha, float(lower), float(upper))


# --------------------------------------------------------------------------------------------
# Paired comparison
# --------------------------------------------------------------------------------------------

DECISIONS = ("", "a_better", "b_better", "equivalent")


@dataclass(frozen=True)
class PairedSequence:
    """CS statements after ``n_pairs`` paired throws of A and B.

    ``theta`` is the CS of P(A-only | discordant); ``delta_lower``/``delta_upper`` bound
    p_A - p_B (NaN unless an equivalence ``margin`` was asked for). ``decision`` is
    ``"a_better"`` / ``"b_better"`` once the CS excludes equal rates, ``"equivalent"`` once
    |p_A - p_B| < margin is established, else ``""``."""

    n_pairs: int
    a_only: int
    b_only: int
    alpha: float
    margin: float
    theta: RateSequence
    delta_lower: float
    delta_upper: float
    decision: str


def paired_sequence(a_only: int, b_only: int, n_pairs: int, alpha: float = 0.05,
                    concentration: float = DEFAULT_CONCENTRATION, margin: float = 0.0) -> PairedSequence:
    """Anytime-valid paired comparison from the discordant counts (module docstring).

    ``margin`` = 0: the sign is decided by the theta CS at level alpha. ``margin`` > 0: CSs for
    pi (discordance) and theta at alpha/2 each give a simultaneous bound on the rate difference;
    the decision is "equivalent" when it lies inside (-margin, margin), a sign when it excludes 0.
    """
    a_only, b_only, n_pairs = (int(v) for v in (a_only, b_only, n_pairs))
    discordant = a_only + b_only
    _check_counts(a_only, n_pairs)
    _check_counts(b_only, n_pairs)
    _check_counts(discordant, n_pairs)
    if not (0.0 <= margin < 1.0):
        raise ValueError(f"margin must be in [0, 1), got {margin}")
    if margin == 0.0:
        theta = rate_sequence(a_only, discordant, alpha, concentration)
        d_lo = d_hi = math.nan
        decision = "a_better" if theta.lower > 0.5 else "b_better" if theta.upper < 0.5 else ""
    else:
        theta = rate_sequence(a_only, discordant, alpha / 2, concentration)
        pi = rate_sequence(discordant, n_pairs, alpha / 2, concentration)
        corners = [p * (2 * t - 1) for p in (pi.lower, pi.upper) for t in (theta.lower, theta.upper)]
        d_lo, d_hi = min(corners), max(corners)  # pi (2 theta - 1) is bilinear: extremes at corners
        if d_lo > 0:
            decision = "a_better"
        elif d_hi < 0:
            decision = "b_better"
        elif -margin < d_lo and d_hi < margin:
            decision = "equivalent"
        else:
            decision = ""
    return PairedSequence(n_pairs, a_only, b_only, alpha, margin, theta, d_lo, d_hi, decision)


# --------------------------------------------------------------------------------------------
# Stopping rule: config, decision, and the run loop's state object
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class StopConfig:
    """Sequential stopping of a run (config group ``stop``; all off by default). The run's
    ``trials`` stays the cap; unreachable throws are not counted (as in every rate)."""

    halfwidth: float = 0.0  # stop once the catch-rate CS half-width <= this; 0 = off
    paired: str = ""  # run dir of another controller on the same throws: stop once the paired comparison is decided; "" = off
    margin: float = 0.0  # with ``paired``: also stop once |rate difference| < margin is established; 0 = only a decided sign
    alpha: float = 0.05  # 1 - alpha = coverage of the CS, uniformly over every trial count
    min_trials: int = 0  # never stop before this many counted trials
    check_every: int = 1  # look every this many finished trials of a run (the CS allows any; fewer looks = less CPU)
    concentration: float = DEFAULT_CONCENTRATION  # c of the CS's Beta(c p, c (1 - p)) mixture (pseudo-trials)

    def __post_init__(self) -> None:
        def bad(name: str, allowed: str) -> ValueError:
            return ValueError(f"stop.{name} must be {allowed}, got {getattr(self, name)!r}")

        for name in ("halfwidth", "margin", "alpha", "concentration"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise bad(name, "a finite number")
        if not 0.0 <= self.halfwidth < 0.5:
            raise bad("halfwidth", "in [0, 0.5) (0 = off)")
        if not 0.0 <= self.margin < 1.0:
            raise bad("margin", "in [0, 1) (0 = off)")
        if self.margin > 0 and not self.paired:
            raise bad("margin", "0 unless stop.paired names a reference run")
        if not 0.0 < self.alpha <= 0.5:
            raise bad("alpha", "in (0, 0.5]")
        if not self.concentration > 0:
            raise bad("concentration", "> 0")
        if isinstance(self.min_trials, bool) or not isinstance(self.min_trials, int) or self.min_trials < 0:
            raise bad("min_trials", "an int >= 0")
        if isinstance(self.check_every, bool) or not isinstance(self.check_every, int) or self.check_every < 1:
            raise bad("check_every", "an int >= 1")
        if not isinstance(self.paired, str):
            raise bad("paired", "a run directory path or ''")

    @property
    def enabled(self) -> bool:
        return self.halfwidth > 0 or bool(self.paired)


@dataclass(frozen=True)
class StopDecision:
    """What the rule says after the trials seen so far."""

    stop: bool
    reason: str  # "" | "halfwidth" | "a_better" | "b_better" | "equivalent"
    message: str  # one line for the log
    rate: RateSequence
    paired: PairedSequence | None = None


def stop_decision(cfg: StopConfig, caught: int, n: int,
                  pairs: tuple[int, int, int] | None = None) -> StopDecision:
    """The stopping rule from counts: ``caught`` of ``n`` counted trials; ``pairs`` =
    (a_only, b_only, n_pairs) against the reference run when ``cfg.paired`` is set (this run
    is A). Stops on the first of: paired comparison decided, CS half-width <= ``halfwidth``;
    never before ``min_trials``."""
    rate = rate_sequence(caught, n, cfg.alpha, cfg.concentration)
    paired = None
    if cfg.paired:
        if pairs is None:
            raise ValueError("stop.paired is set: pass pairs=(a_only, b_only, n_pairs)")
        paired = paired_sequence(*pairs, alpha=cfg.alpha, concentration=cfg.concentration,
                                 margin=cfg.margin)
    pct = 100.0 * (1 - cfg.alpha)
    text = (f"catch rate {rate.estimate:.3f}, {pct:g}% CS [{rate.lower:.3f}, {rate.upper:.3f}] "
            f"after {n} trials")
    reason = ""
    if n >= cfg.min_trials:
        if paired is not None and paired.decision:
            reason = paired.decision
        elif cfg.halfwidth > 0 and rate.halfwidth <= cfg.halfwidth:
            reason = "halfwidth"
    if paired is not None:
        text += (f"; vs {cfg.paired}: {paired.a_only} A-only / {paired.b_only} B-only of "
                 f"{paired.n_pairs} pairs")
        if cfg.margin > 0:
            text += f", rate difference in [{paired.delta_lower:+.3f}, {paired.delta_upper:+.3f}]"
    if reason == "halfwidth":
        text = f"stop: half-width {rate.halfwidth:.3f} <= {cfg.halfwidth:g}; " + text
    elif reason:
        text = f"stop: {reason.replace('_', ' ')}; " + text
    return StopDecision(bool(reason), reason, text, rate, paired)


@dataclass
class SequentialStop:
    """The run loop's stopping state: counts of this run's trials and of its pairs with a
    reference run (``reference``: trial index -> caught, reachable trials only).

    ``add`` is idempotent per trial index (a resumed run may feed its finished trials again)."""

    cfg: StopConfig
    reference: Mapping[int, bool] | None = None
    _seen: dict[int, bool] = field(default_factory=dict, repr=False)
    _counts: list[int] = field(default_factory=lambda: [0, 0, 0, 0, 0], repr=False)  # caught, n, a_only, b_only, pairs

    def __post_init__(self) -> None:
        if self.cfg.paired and self.reference is None:
            raise ValueError("stop.paired is set: give the reference run's outcomes (trial -> caught)")

    def add(self, trial: int, caught: bool, counted: bool = True) -> StopDecision:
        """Record one finished trial (``counted`` False for an unreachable throw) and decide."""
        self.record(trial, caught, counted)
        return self.decision()

    def record(self, trial: int, caught: bool, counted: bool = True) -> None:
        """Count one finished trial without deciding (the run loop decides every ``check_every``)."""
        trial = int(trial)
        if counted and trial not in self._seen:
            caught = bool(caught)
            self._seen[trial] = caught
            c = self._counts
            c[0] += caught
            c[1] += 1
            if self.reference is not None and trial in self.reference:
                ref = bool(self.reference[trial])
                c[2] += caught and not ref
                c[3] += ref and not caught
                c[4] += 1

    def extend(self, outcomes: Iterable[tuple[int, bool, bool]]) -> StopDecision:
        """``add`` for each (trial, caught, counted), e.g. the finished trials of a resumed run."""
        for trial, caught, counted in outcomes:
            self.record(trial, caught, counted)
        return self.decision()

    def decision(self) -> StopDecision:
        caught, n, a_only, b_only, pairs = self._counts
        return stop_decision(self.cfg, caught, n, (a_only, b_only, pairs) if self.cfg.paired else None)


def outcomes_by_trial(trials: pd.DataFrame) -> dict[int, bool]:
    """trial -> caught for the reachable trials of a run's records (columns ``trial``,
    ``caught``, ``outcome``): the ``reference`` of :class:`SequentialStop` for ``stop.paired``."""
    keep = reachable_mask(trials)
    return {int(t): bool(c) for t, c in zip(trials["trial"][keep], trials["caught"][keep])}
