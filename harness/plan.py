"""``python -m harness.plan`` (``agile-catch-plan``): how many throws a study needs.

Two questions, both printed by default:

* **interval** — how many throws for a catch-rate interval of a given half-width at an
  expected rate? Exact search over n with the Clopper–Pearson interval the summaries print
  (``harness.stats.clopper_pearson``): the smallest n whose interval around k = round(rate n)
  has (upper - lower) / 2 <= the half-width, and the n from which it stays so. Also the n at
  which the anytime-valid confidence sequence of ``stop.halfwidth`` (``harness.sequential``)
  reaches the same half-width, i.e. what sequential stopping costs at that rate.
* **paired** — how many paired throws (both controllers on the same ledger) for the exact
  McNemar test (``harness.stats.mcnemar_exact``, two-sided) to detect rate A vs rate B with a
  given power? Power needs the discordance, which the two rates alone do not fix: it is set by
  the correlation of the two controllers' catches on the same throw (``--correlation``,
  default 0 = independent given the throw) or given directly (``--discordant``). Power is exact:
  the number of discordant pairs D ~ Binomial(n, pi) and, given D, the A-only count
  ~ Binomial(D, theta), summed over McNemar's exact rejection region. Printed beside it:
  Connor's (1987) normal approximation, and the distribution of the stopping time of the
  sequential paired rule (``stop.paired``) by simulation.

Examples::

    python -m harness.plan                                  # both questions, the defaults
    python -m harness.plan --only interval --rate 0.95 --halfwidth 0.03
    python -m harness.plan --only paired --rate-a 0.85 --rate-b 0.75 --correlation 0.3 --power 0.9
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from dataclasses import asdict, dataclass

import numpy as np
from scipy import stats as st

from harness.sequential import DEFAULT_CONCENTRATION, log_mixture_martingale, rate_sequence
from harness.stats import clopper_pearson

MAX_N = 200_000


class PlanError(ValueError):
    """An input outside its allowed range (the message names the option)."""


def _require(name: str, value: float, lo: float, hi: float, lo_open: bool = True, hi_open: bool = True) -> None:
    """Raise PlanError naming ``name`` (and its command-line option) unless value is in range."""
    ok = (lo < value if lo_open else lo <= value) and (value < hi if hi_open else value <= hi)
    if not (ok and math.isfinite(value)):
        lb, rb = "(" if lo_open else "[", ")" if hi_open else "]"
        raise PlanError(f"{name} (--{name.replace('_', '-')}) must be in {lb}{lo:g}, {hi:g}{rb}, got {value:g}")


# --------------------------------------------------------------------------------------------
# Interval width
# --------------------------------------------------------------------------------------------


def clopper_pearson_halfwidths(n: np.ndarray, rate: float, level: float = 0.95) -> np.ndarray:
    """(len(n),) half-widths (upper - lower) / 2 of the Clopper–Pearson interval at
    k = round(rate n), vectorised over n (the same interval as ``harness.stats.clopper_pearson``)."""
    n = np.asarray(n, dtype=np.int64)
    k = np.rint(rate * n).astype(np.int64)
    a = 1.0 - level
    with np.errstate(invalid="ignore"):
        lo = np.where(k > 0, st.beta.ppf(a / 2, np.maximum(k, 1), n - k + 1), 0.0)
        hi = np.where(k < n, st.beta.ppf(1 - a / 2, k + 1, np.maximum(n - k, 1)), 1.0)
    return (hi - lo) / 2.0


@dataclass(frozen=True)
class IntervalPlan:
    rate: float
    halfwidth: float  # target (upper - lower) / 2
    level: float
    n: int  # smallest n meeting the target
    n_stable: int  # smallest n from which every larger n (checked to 2 n) meets it
    k: int  # round(rate n)
    lower: float  # Clopper–Pearson interval at (k, n)
    upper: float
    achieved: float  # its half-width
    n_sequential: int  # smallest n at which the anytime-valid CS (stop.halfwidth) meets it at k = round(rate n)


def interval_sample_size(rate: float = 0.8, halfwidth: float = 0.05, level: float = 0.95) -> IntervalPlan:
    """Exact search for the throws giving a Clopper–Pearson half-width <= ``halfwidth``."""
    _require("rate", rate, 0.0, 1.0, lo_open=False, hi_open=False)
    _require("halfwidth", halfwidth, 0.0, 0.5)
    _require("level", level, 0.0, 1.0)
    z = st.norm.ppf(0.5 + level / 2)
    guess = max(1, int(z * z * max(rate * (1 - rate), 0.01) / halfwidth**2))
    top = min(MAX_N, 4 * guess + 100)
    ns = np.arange(1, top + 1)
    ok = clopper_pearson_halfwidths(ns, rate, level) <= halfwidth
    if not ok.any():
        raise PlanError(f"halfwidth {halfwidth:g} needs more than {top} throws at rate {rate:g}")
    n = int(ns[ok.argmax()])
    fails = np.flatnonzero(~ok[: min(top, 2 * n)])
    n_stable = int(ns[fails[-1] + 1]) if fails.size else 1
    k = int(round(rate * n))
    lower, upper = clopper_pearson(k, n, level)

    def cs_ok(m: int) -> bool:
        return rate_sequence(int(round(rate * m)), m, 1 - level, DEFAULT_CONCENTRATION).halfwidth <= halfwidth

    lo_n, hi_n = n, n  # the CS is wider than the fixed-n interval: search upward, then bisect
    while not cs_ok(hi_n):
        lo_n, hi_n = hi_n, 2 * hi_n
        if hi_n > MAX_N:
            raise PlanError(f"halfwidth {halfwidth:g} needs more than {MAX_N} throws sequentially")
    while hi_n - lo_n > 1:
        mid = (lo_n + hi_n) // 2
        lo_n, hi_n = (lo_n, mid) if cs_ok(mid) else (mid, hi_n)
    return IntervalPlan(rate, halfwidth, level, n, n_stable, k, lower, upper, (upper - lower) / 2, hi_n)


# --------------------------------------------------------------------------------------------
# Paired McNemar power
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Discordance:
    """Cell probabilities of one paired throw: A caught and B missed (``a_only``), the reverse
    (``b_only``); ``assumption`` says where they came from."""

    rate_a: float
    rate_b: float
    a_only: float
    b_only: float
    assumption: str

    @property
    def discordant(self) -> float:
        return self.a_only + self.b_only

    @property
    def theta(self) -> float:
        """P(A only | discordant)."""
        return self.a_only / self.discordant


def discordance(rate_a: float, rate_b: float, correlation: float | None = 0.0,
                discordant: float | None = None) -> Discordance:
    """Cell probabilities from the two rates and either the correlation (phi coefficient) of
    the two controllers' catches on the same throw, or the discordant fraction itself."""
    _require("rate_a", rate_a, 0.0, 1.0, lo_open=False, hi_open=False)
    _require("rate_b", rate_b, 0.0, 1.0, lo_open=False, hi_open=False)
    if rate_a == rate_b:
        raise PlanError(f"rate_a and rate_b (--rate-a, --rate-b) must differ (no difference to detect), got {rate_a:g} twice")
    both_lo, both_hi = max(0.0, rate_a + rate_b - 1.0), min(rate_a, rate_b)
    if discordant is not None:
        d_lo, d_hi = rate_a + rate_b - 2 * both_hi, rate_a + rate_b - 2 * both_lo
        if not (d_lo <= discordant <= d_hi) or not math.isfinite(discordant):
            raise PlanError(f"discordant (--discordant) must be in [{d_lo:g}, {d_hi:g}] for rates {rate_a:g} and {rate_b:g}, "
                            f"got {discordant:g}")
        both = (rate_a + rate_b - discordant) / 2
        how = f"discordant fraction {discordant:g} (given)"
    else:
        sd = math.sqrt(rate_a * (1 - rate_a) * rate_b * (1 - rate_b))
        r_lo = (both_lo - rate_a * rate_b) / sd if sd else 0.0
        r_hi = (both_hi - rate_a * rate_b) / sd if sd else 0.0
        if not (r_lo - 1e-12 <= correlation <= r_hi + 1e-12) or not math.isfinite(correlation):
            raise PlanError(f"correlation (--correlation) must be in [{r_lo:.3f}, {r_hi:.3f}] for rates {rate_a:g} and {rate_b:g}, "
                            f"got {correlation:g}")
        both = min(max(rate_a * rate_b + correlation * sd, both_lo), both_hi)
        how = ("catches independent given the throw (correlation 0)" if correlation == 0
               else f"correlation {correlation:g} between the two controllers' catches on a throw")
    return Discordance(rate_a, rate_b, rate_a - both, rate_b - both, how)


def mcnemar_critical(d: np.ndarray, alpha: float) -> np.ndarray:
    """For each number of discordant pairs d: the largest c with exact two-sided McNemar
    p = min(1, 2 P[Bin(d, 1/2) <= c]) <= alpha (reject when min(b, d - b) <= c), or -1."""
    d = np.asarray(d, dtype=np.int64)
    c = st.binom.ppf(alpha / 2, d, 0.5).astype(np.int64)  # smallest c with P[<= c] >= alpha / 2
    over = st.binom.cdf(c, d, 0.5) > (alpha / 2) * (1 + 1e-12)
    return np.where(d > 0, c - over, -1)


def mcnemar_power(n: int, cells: Discordance, alpha: float = 0.05) -> float:
    """Exact power of the two-sided exact McNemar test with ``n`` pairs."""
    d = np.arange(n + 1)
    crit = mcnemar_critical(d, alpha)
    theta = cells.theta
    lower = np.where(crit >= 0, st.binom.cdf(crit, d, theta), 0.0)  # b <= c
    upper = np.where(crit >= 0, st.binom.sf(d - crit - 1, d, theta), 0.0)  # b >= d - c
    given_d = np.where(crit >= 0, lower + upper, 0.0)
    return float(np.sum(st.binom.pmf(d, n, cells.discordant) * given_d))


def connor_sample_size(cells: Discordance, alpha: float = 0.05, power: float = 0.8) -> int:
    """Connor (1987) normal approximation for McNemar:
    n = (z_{1-alpha/2} sqrt(pi) + z_power sqrt(pi - delta^2))^2 / delta^2, delta = p_A - p_B."""
    za, zb = st.norm.ppf(1 - alpha / 2), st.norm.ppf(power)
    pi, delta = cells.discordant, cells.a_only - cells.b_only
    return int(math.ceil((za * math.sqrt(pi) + zb * math.sqrt(pi - delta**2)) ** 2 / delta**2))


@dataclass(frozen=True)
class SequentialSimulation:
    """Stopping time of the sequential paired rule (``stop.paired``, margin 0) by simulation."""

    runs: int
    cap: int  # pairs at most per run
    decided: float  # share of runs decided within the cap
    wrong_sign: float  # share of runs decided the wrong way
    median: float  # of the stopping time over decided runs (pairs)
    p90: float


def simulate_sequential_paired(cells: Discordance, alpha: float = 0.05, cap: int = 2000, runs: int = 2000,
                               seed: int = 0) -> SequentialSimulation:
    """Simulate ``runs`` sequences of paired throws and stop each at the first pair where the
    anytime-valid CS for P(A only | discordant) excludes 1/2 (``harness.sequential``)."""
    rng = np.random.default_rng(seed)
    u = rng.random((runs, cap))
    a_only = np.cumsum(u < cells.a_only, axis=1)
    b_only = np.cumsum((u >= cells.a_only) & (u < cells.discordant), axis=1)
    rejected = log_mixture_martingale(0.5, a_only, a_only + b_only) >= math.log(1 / alpha)
    decided = rejected.any(axis=1)
    first = rejected.argmax(axis=1)
    idx = np.arange(runs)
    truth_a = cells.a_only > cells.b_only
    wrong = decided & ((a_only[idx, first] > b_only[idx, first]) != truth_a)
    stops = first[decided] + 1
    return SequentialSimulation(
        runs, cap, float(decided.mean()), float(wrong.mean()),
        float(np.median(stops)) if stops.size else math.nan,
        float(np.percentile(stops, 90)) if stops.size else math.nan,
    )


@dataclass(frozen=True)
class PairedPlan:
    cells: Discordance
    alpha: float
    power: float  # target
    n: int  # smallest n with exact power >= target
    n_stable: int  # smallest n from which every larger n (checked to 1.5 n) has it
    achieved: float  # exact power at n
    n_connor: int
    sequential: SequentialSimulation | None


def paired_sample_size(rate_a: float = 0.85, rate_b: float = 0.75, alpha: float = 0.05, power: float = 0.8,
                       correlation: float | None = 0.0, discordant: float | None = None,
                       simulations: int = 2000, seed: int = 0) -> PairedPlan:
    """Exact search for the paired throws giving McNemar ``power`` (module docstring)."""
    _require("alpha", alpha, 0.0, 0.5, hi_open=False)
    _require("power", power, 0.0, 1.0)
    if isinstance(simulations, bool) or simulations < 0:
        raise PlanError(f"simulations (--simulations) must be an int >= 0, got {simulations}")
    cells = discordance(rate_a, rate_b, correlation, discordant)
    n_connor = connor_sample_size(cells, alpha, power)
    n = max(1, n_connor // 2)
    while mcnemar_power(n, cells, alpha) < power:
        n += 1
        if n > MAX_N:
            raise PlanError(f"power {power:g} needs more than {MAX_N} pairs")
    achieved = mcnemar_power(n, cells, alpha)
    n_stable, m = n, n + 1
    while m <= int(1.5 * n) + 1:  # power saw-tooths with n (discreteness): where it stays above
        if mcnemar_power(m, cells, alpha) < power:
            n_stable = m + 1
        m += 1
    seq = (simulate_sequential_paired(cells, alpha, cap=max(4 * n, 200), runs=simulations, seed=seed)
           if simulations else None)
    return PairedPlan(cells, alpha, power, n, n_stable, achieved, n_connor, seq)


# --------------------------------------------------------------------------------------------
# CLI
# --------------------------------------------------------------------------------------------


def format_interval(p: IntervalPlan) -> str:
    pct = f"{100 * p.level:g}%"
    lines = [
        f"Interval: catch rate {100 * p.rate:g}% +/- {100 * p.halfwidth:g}% ({pct} Clopper-Pearson, "
        f"half-width = (upper - lower) / 2)",
        f"  {p.n} throws (k = {p.k}: {100 * p.lower:.1f}-{100 * p.upper:.1f}%, half-width {100 * p.achieved:.2f}%)"
        + ("" if p.n_stable == p.n else f"; every n >= {p.n_stable} meets it"),
        f"  sequential (stop.halfwidth={p.halfwidth:g}, anytime-valid CS): stops at about {p.n_sequential} throws "
        f"if the rate is {100 * p.rate:g}% (fewer if it is nearer 0 or 100%)",
    ]
    return "\n".join(lines)


def format_paired(p: PairedPlan) -> str:
    c = p.cells
    lines = [
        f"Paired: A {100 * c.rate_a:g}% vs B {100 * c.rate_b:g}% on the same throws, exact McNemar "
        f"(two-sided alpha = {p.alpha:g}), power {100 * p.power:g}%",
        f"  assumption: {c.assumption}: discordant pairs {100 * c.discordant:.2f}% "
        f"(A only {100 * c.a_only:.2f}%, B only {100 * c.b_only:.2f}%)",
        f"  {p.n} paired throws (exact power {100 * p.achieved:.1f}%)"
        + ("" if p.n_stable == p.n else f"; every n >= {p.n_stable} has it")
        + f"; normal approximation (Connor 1987): {p.n_connor}",
    ]
    s = p.sequential
    if s is not None:
        lines.append(
            f"  sequential (stop.paired, anytime-valid): median {s.median:.0f}, 90th percentile {s.p90:.0f} pairs; "
            f"decided within {s.cap} in {100 * s.decided:.1f}% of {s.runs} simulated runs, "
            f"wrong way in {100 * s.wrong_sign:.1f}%")
    return "\n".join(lines)


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="agile-catch-plan",
        description="How many throws: a catch-rate interval of a given width, and a paired "
                    "(McNemar) comparison of two controllers with a given power. Prints both.",
    )
    parser.add_argument("--only", choices=("interval", "paired"), help="answer one question only")
    parser.add_argument("--json", action="store_true", help="print the results as JSON")
    iv = parser.add_argument_group("interval")
    iv.add_argument("--rate", type=float, default=0.8, help="expected catch rate (default 0.8)")
    iv.add_argument("--halfwidth", type=float, default=0.05, help="target half-width (default 0.05)")
    iv.add_argument("--level", type=float, default=0.95, help="interval confidence level (default 0.95)")
    pr = parser.add_argument_group("paired")
    pr.add_argument("--rate-a", type=float, default=0.85, help="rate of controller A (default 0.85, SQP)")
    pr.add_argument("--rate-b", type=float, default=0.75, help="rate of controller B (default 0.75, BGS)")
    pr.add_argument("--alpha", type=float, default=0.05, help="two-sided test level (default 0.05)")
    pr.add_argument("--power", type=float, default=0.8, help="target power (default 0.8)")
    g = pr.add_mutually_exclusive_group()
    g.add_argument("--correlation", type=float, default=0.0,
                   help="correlation of the two controllers' catches on a throw (default 0: independent)")
    g.add_argument("--discordant", type=float, default=None,
                   help="fraction of throws where exactly one controller catches (instead of --correlation)")
    pr.add_argument("--simulations", type=int, default=2000,
                    help="simulated runs of the sequential rule (0 = skip; default 2000)")
    return parser


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    results: dict = {}
    text: list[str] = []
    try:
        if args.only in (None, "interval"):
            ip = interval_sample_size(args.rate, args.halfwidth, args.level)
            results["interval"] = asdict(ip)
            text.append(format_interval(ip))
        if args.only in (None, "paired"):
            correlation = None if args.discordant is not None else args.correlation
            pp = paired_sample_size(args.rate_a, args.rate_b, args.alpha, args.power, correlation,
                                    args.discordant, args.simulations)
            results["paired"] = asdict(pp)
            text.append(format_paired(pp))
    except PlanError as exc:
        print(f"plan error: {exc}", file=sys.stderr)
        return 2
    print(json.dumps(results, indent=2) if args.json else "\n\n".join(text))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
