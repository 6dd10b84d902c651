"""Statistics for catch-rate evaluations: exact intervals, paired/unpaired tests, report tables.

The core (:func:`clopper_pearson`, :func:`mcnemar_exact`, :func:`paired_table`, :func:`holm`,
:func:`unpaired_test`) is pure numpy/scipy; pandas appears only in the table builders
(:func:`summary_table`, :func:`sweep_table`, :func:`mcnemar_table`, :func:`format_markdown`).

Conventions (the ones a reader of the tables must know):

* **Unreachable throws are not trials of the controller.** A record is unreachable when its
  ``outcome`` is ``"unreachable"`` (or, when the frame has a boolean ``reachable`` column, when
  that is False). They are excluded from every denominator and reported as one count in a final
  ``split="unreachable"`` row whose ``n`` is that count and whose ``caught``/``rate``/CI cells are
  blank (NA). A row, not ``DataFrame.attrs``: rows survive ``concat``/``groupby``/Parquet, attrs
  do not, and the count then appears in every per-job block of :func:`sweep_table`.
* Every other outcome (missed, rim_hit, bounce_out, dropped, solver_fail, fault: the failure
  taxonomy of :mod:`harness.metrics`) is a reachable trial that was not caught: it counts in
  ``n`` and not in ``caught``, and in its own column (``OUTCOME_COLUMNS``) of the ``all`` and
  ``throw_side=*`` rows (counts; ``caught`` plus these columns is ``n``). The ``catch_side=*``
  and ``unreachable`` rows leave those columns blank (NA).
* ``throw_side=*`` rows are catch *rates*: n = reachable throws to that side, k = caught.
* ``catch_side=*`` rows are the **distribution of catches over the two catch poses** (the paper's
  Figure 3, right): n = all catches, k = catches made with that pose, so ``rate`` is the share of
  catches made on that side, with a Clopper–Pearson interval on that share. A caught trial with no
  recorded pose (``catch_side == ""``) counts in n of both rows and in k of neither, so the two
  shares then sum to less than 1.
* Empty bins (n = 0) give NaN in the frame and print as "—" (never "nan").
* Paired tests pair trials of two controllers on the same throw, i.e. the same ``(seed, trial)``
  under the same thrower/backend; the throw ledger depends only on those keys (ARCHITECTURE
  pattern 5), so both controllers faced the identical ball.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd
from scipy import stats as _st

from harness.protocols import Outcome

__all__ = [
    "PairedComparison",
    "UnpairedComparison",
    "clopper_pearson",
    "mcnemar_exact",
    "paired_table",
    "holm",
    "unpaired_test",
    "summary_table",
    "sweep_table",
    "mcnemar_table",
    "format_markdown",
    "SUMMARY_COLUMNS",
    "OUTCOME_COLUMNS",
]

SUMMARY_COLUMNS = ("split", "n", "caught", "rate", "ci_low", "ci_high")
# failure kinds counted per split: every outcome of a reachable trial other than caught
OUTCOME_COLUMNS = tuple(o.value for o in Outcome if o not in (Outcome.CAUGHT, Outcome.UNREACHABLE))
UNREACHABLE_SPLIT = "unreachable"
_SIDES = ("left", "right")


# --------------------------------------------------------------------------------------------
# Pure core
# --------------------------------------------------------------------------------------------


def _check_count(name: str, value: int) -> int:
    if isinstance(value, bool) or not float(value).is_integer():
        raise ValueError(f"{name} must be an integer count, got {value!r}")
    value = int(value)
    if value < 0:
        raise ValueError(f"{name} must be >= 0, got {value}")
    return value


def clopper_pearson(k: int, n: int, level: float = 0.95) -> tuple[float, float]:
    """Exact (Clopper–Pearson) two-sided interval for a binomial proportion k/n.

    Returns (nan, nan) for n = 0 (an empty bin; tables print it as "—").
    Raises ValueError unless 0 <= k <= n and 0 < level < 1.
    """
    k, n = _check_count("k", k), _check_count("n", n)
    if k > n:
        raise ValueError(f"need 0 <= k <= n, got k={k}, n={n}")
    if not 0.0 < level < 1.0:
        raise ValueError(f"level must be in (0, 1), got {level}")
    if n == 0:
        return (math.nan, math.nan)
    ci = _st.binomtest(k, n).proportion_ci(confidence_level=level, method="exact")
    return (float(ci.low), float(ci.high))


def mcnemar_exact(b: int, c: int) -> float:
    """Two-sided exact McNemar p-value from the discordant counts.

    b = pairs where A caught and B missed, c = the reverse. Under H0 each discordant pair is
    A-only with probability 1/2, so p = binomtest(min(b, c), b + c, 0.5) (two-sided), which is
    min(1, 2 * P[Bin(b + c, 1/2) <= min(b, c)]). p = 1 when b + c = 0.
    """
    b, c = _check_count("b", b), _check_count("c", c)
    n = b + c
    if n == 0:
        return 1.0
    return float(_st.binomtest(min(b, c), n, 0.5, alternative="two-sided").pvalue)


@dataclass(frozen=True)
class PairedComparison:
    """2x2 paired outcome table of controllers A and B on the same n throws."""

    n: int  # pairs
    both: int  # A caught and B caught
    a_only: int  # A caught, B missed (McNemar b)
    b_only: int  # B caught, A missed (McNemar c)
    neither: int
    p_value: float  # exact McNemar, two-sided
    rate_a: float  # (both + a_only) / n, nan if n = 0
    rate_b: float  # (both + b_only) / n, nan if n = 0


def paired_table(a: np.ndarray, b: np.ndarray) -> PairedComparison:
    """Paired comparison of two aligned boolean arrays (element i = the same throw)."""
    a = np.asarray(a)
    b = np.asarray(b)
    if a.shape != b.shape or a.ndim != 1:
        raise ValueError(f"a and b must be 1-D and the same length, got {a.shape} and {b.shape}")
    if a.dtype != bool or b.dtype != bool:
        raise ValueError(f"a and b must be boolean arrays, got {a.dtype} and {b.dtype}")
    n = int(a.size)
    both = int(np.sum(a & b))
    a_only = int(np.sum(a & ~b))
    b_only = int(np.sum(~a & b))
    neither = n - both - a_only - b_only
    rate_a = (both + a_only) / n if n else math.nan
    rate_b = (both + b_only) / n if n else math.nan
    return PairedComparison(
        n=n,
        both=both,
        a_only=a_only,
        b_only=b_only,
        neither=neither,
        p_value=mcnemar_exact(a_only, b_only),
        rate_a=rate_a,
        rate_b=rate_b,
    )


def holm(p_values: Sequence[float] | np.ndarray) -> np.ndarray:
    """Holm–Bonferroni adjusted p-values, in the input order (monotone, capped at 1).

    adj_(i) = max_{j <= i} min(1, (m - j + 1) p_(j)) over the ascending order. NaN entries stay
    NaN and do not count in m.
    """
    p = np.asarray(p_values, dtype=float)
    if p.ndim != 1:
        raise ValueError(f"p_values must be 1-D, got shape {p.shape}")
    finite = ~np.isnan(p)
    if np.any((p[finite] < 0) | (p[finite] > 1)):
        raise ValueError("p-values must lie in [0, 1]")
    out = np.full(p.shape, np.nan)
    idx = np.flatnonzero(finite)
    m = idx.size
    if m == 0:
        return out
    order = idx[np.argsort(p[idx], kind="stable")]
    scaled = (m - np.arange(m)) * p[order]
    out[order] = np.minimum(1.0, np.maximum.accumulate(scaled))
    return out


@dataclass(frozen=True)
class UnpairedComparison:
    """Two independent binomial samples: k1/n1 vs k2/n2, two-sided exact test."""

    k1: int
    n1: int
    k2: int
    n2: int
    rate1: float  # k1 / n1, nan if n1 = 0
    rate2: float  # k2 / n2, nan if n2 = 0
    p_value: float  # nan when either sample is empty
    method: str  # "fisher" or "barnard"


def unpaired_test(k1: int, n1: int, k2: int, n2: int, method: str = "fisher") -> UnpairedComparison:
    """Two-sided exact test of k1/n1 vs k2/n2 (different throws, e.g. sim vs hardware).

    method="fisher": scipy.stats.fisher_exact (conditional); "barnard": scipy.stats.barnard_exact
    (unconditional, pooled Wald statistic, usually more powerful for small n). p is NaN when either
    sample is empty: there is nothing to compare.
    """
    k1, n1, k2, n2 = (_check_count(s, v) for s, v in (("k1", k1), ("n1", n1), ("k2", k2), ("n2", n2)))
    if k1 > n1 or k2 > n2:
        raise ValueError(f"need k <= n, got k1={k1}, n1={n1}, k2={k2}, n2={n2}")
    if method not in ("fisher", "barnard"):
        raise ValueError(f"method must be 'fisher' or 'barnard', got {method!r}")
    rate1 = k1 / n1 if n1 else math.nan
    rate2 = k2 / n2 if n2 else math.nan
    if n1 == 0 or n2 == 0:
        p = math.nan
    else:
        # columns are the two binomial samples (barnard_exact's convention; fisher is symmetric)
        table = np.array([[k1, k2], [n1 - k1, n2 - k2]])
        if method == "fisher":
            p = float(_st.fisher_exact(table, alternative="two-sided").pvalue)
        else:
            p = float(_st.barnard_exact(table, alternative="two-sided").pvalue)
        p = min(1.0, p)
    return UnpairedComparison(k1, n1, k2, n2, rate1, rate2, p, method)


# --------------------------------------------------------------------------------------------
# Table builders (pandas)
# --------------------------------------------------------------------------------------------


def _require(df: pd.DataFrame, columns: Sequence[str]) -> None:
    missing = [c for c in columns if c not in df.columns]
    if missing:
        raise KeyError(f"trial records lack column(s) {missing}; have {list(df.columns)}")


def _caught(df: pd.DataFrame) -> np.ndarray:
    col = df["caught"]
    if col.isna().any():
        raise ValueError("column 'caught' has missing values")
    return col.to_numpy(dtype=bool)


def reachable_mask(df: pd.DataFrame) -> np.ndarray:
    """(N,) bool: the trials that count. Unreachable throws (outcome ``unreachable`` or
    ``reachable`` False) are not trials of the controller and leave every denominator."""
    return ~_unreachable(df)


def _unreachable(df: pd.DataFrame) -> np.ndarray:
    mask = (df["outcome"].astype(str) == UNREACHABLE_SPLIT).to_numpy()
    if "reachable" in df.columns:
        mask = mask | ~df["reachable"].fillna(True).to_numpy(dtype=bool)
    return mask


def _row(split: str, k: int, n: int) -> dict:
    lo, hi = clopper_pearson(k, n)
    return {
        "split": split,
        "n": n,
        "caught": k,
        "rate": k / n if n else math.nan,
        "ci_low": lo,
        "ci_high": hi,
    }


def summary_table(df: pd.DataFrame) -> pd.DataFrame:
    """Catch-rate summary of one job's trial records, Clopper–Pearson 95% intervals.

    Rows (column ``split``): ``all``; ``throw_side=left|right`` (rate among reachable throws to
    that side); ``catch_side=left|right`` (n = all catches, k = catches with that pose: the
    left/right distribution of catches, Figure 3 right); ``unreachable`` (n = count of
    unreachable throws, other cells NA). Unreachable throws are excluded from every other row.
    Columns: split, n, caught, rate, ci_low, ci_high, then the failure counts ``OUTCOME_COLUMNS``.
    See the module docstring.
    """
    _require(df, ("caught", "outcome", "throw_side", "catch_side"))
    unreachable = _unreachable(df)
    caught = _caught(df)[~unreachable]
    throw_side = df["throw_side"].fillna("").astype(str).to_numpy()[~unreachable]
    catch_side = df["catch_side"].fillna("").astype(str).to_numpy()[~unreachable]
    outcome = df["outcome"].astype(str).to_numpy()[~unreachable]

    def failures(sel: np.ndarray) -> dict:
        return {kind: int(np.sum(sel & ~caught & (outcome == kind))) for kind in OUTCOME_COLUMNS}

    rows = [{**_row("all", int(caught.sum()), int(caught.size)), **failures(np.ones(caught.size, bool))}]
    for side in _SIDES:
        sel = throw_side == side
        rows.append({**_row(f"throw_side={side}", int(caught[sel].sum()), int(sel.sum())), **failures(sel)})
    n_catches = int(caught.sum())
    for side in _SIDES:
        rows.append(_row(f"catch_side={side}", int(np.sum(caught & (catch_side == side))), n_catches))
    table = pd.DataFrame(rows, columns=[*SUMMARY_COLUMNS, *OUTCOME_COLUMNS])
    for col in ("caught", *OUTCOME_COLUMNS):
        table[col] = table[col].astype("Int64")
    unreach = pd.DataFrame(
        {
            "split": [UNREACHABLE_SPLIT],
            "n": [int(unreachable.sum())],
            "caught": pd.array([pd.NA], dtype="Int64"),
            "rate": [math.nan],
            "ci_low": [math.nan],
            "ci_high": [math.nan],
            **{c: pd.array([pd.NA], dtype="Int64") for c in OUTCOME_COLUMNS},
        }
    )
    return pd.concat([table, unreach], ignore_index=True)


def sweep_table(
    df: pd.DataFrame, by: Sequence[str] = ("controller", "thrower", "backend")
) -> pd.DataFrame:
    """:func:`summary_table` for each job (group of ``by``), group columns first, stacked."""
    by = list(by)
    _require(df, by)
    blocks = []
    for key, group in df.groupby(by, sort=True, dropna=False):
        block = summary_table(group)
        for name, value in zip(by, key, strict=True):
            block.insert(by.index(name), name, value)
        blocks.append(block)
    if not blocks:
        return pd.DataFrame(columns=[*by, *SUMMARY_COLUMNS, *OUTCOME_COLUMNS])
    return pd.concat(blocks, ignore_index=True)


def mcnemar_table(
    df: pd.DataFrame,
    pair_key: str | Sequence[str] = ("seed", "trial"),
    by: Sequence[str] = ("thrower", "backend"),
    between: str = "controller",
) -> pd.DataFrame:
    """Exact McNemar tests for every pair of ``between`` values within each ``by`` condition.

    Trials are paired on ``pair_key`` (default: the throw's (seed, trial)); only keys present for
    both controllers and reachable for both are used. Columns: by..., ``{between}_a``,
    ``{between}_b``, n_pairs, both, a_only, b_only, neither, rate_a, rate_b, p_value, p_holm, where
    p_holm is Holm-adjusted across the conditions of the same controller pair. Controller pairs
    are the sorted combinations (a < b). A duplicated key within one controller raises ValueError.
    """
    keys = [pair_key] if isinstance(pair_key, str) else list(pair_key)
    by = list(by)
    _require(df, [*keys, *by, between, "caught", "outcome"])
    data = df[[*by, between, *keys]].copy()
    data["_caught"] = _caught(df)
    data["_reachable"] = ~_unreachable(df)
    dup = data.duplicated([*by, between, *keys])
    if dup.any():
        first = data.loc[dup].iloc[0]
        raise ValueError(
            f"duplicate trial key {dict(first[[*by, between, *keys]])}: cannot pair trials"
        )

    a_col, b_col = f"{between}_a", f"{between}_b"
    rows = []
    groups = data.groupby(by, sort=True, dropna=False) if by else [((), data)]
    for cond, group in groups:
        cond = cond if isinstance(cond, tuple) else (cond,)
        controllers = sorted(group[between].unique())
        reach = group.loc[group["_reachable"]]
        per = {c: reach.loc[reach[between] == c].set_index(keys)["_caught"] for c in controllers}
        for ca, cb in itertools.combinations(controllers, 2):
            # inner join: only throws run (and reachable) for both controllers
            joined = pd.concat([per[ca], per[cb]], axis=1, join="inner", keys=["a", "b"])
            pc = paired_table(joined["a"].to_numpy(dtype=bool), joined["b"].to_numpy(dtype=bool))
            rows.append(
                {
                    **dict(zip(by, cond, strict=True)),
                    a_col: ca,
                    b_col: cb,
                    "n_pairs": pc.n,
                    "both": pc.both,
                    "a_only": pc.a_only,
                    "b_only": pc.b_only,
                    "neither": pc.neither,
                    "rate_a": pc.rate_a,
                    "rate_b": pc.rate_b,
                    "p_value": pc.p_value,
                }
            )
    columns = [*by, a_col, b_col, "n_pairs", "both", "a_only", "b_only", "neither",
               "rate_a", "rate_b", "p_value", "p_holm"]  # fmt: skip
    if not rows:
        return pd.DataFrame(columns=columns)
    out = pd.DataFrame(rows)
    out["p_holm"] = math.nan
    for _, idx in out.groupby([a_col, b_col], sort=False).groups.items():
        out.loc[idx, "p_holm"] = holm(out.loc[idx, "p_value"].to_numpy())
    return out[columns]


_PERCENT_COLUMNS = {"rate", "rate_a", "rate_b", "ci_low", "ci_high"}
_P_COLUMNS = {"p_value", "p_holm"}
_DASH = "—"


def _is_missing(value) -> bool:
    return value is None or value is pd.NA or (isinstance(value, float) and math.isnan(value))


def _cell(column: str, value) -> str:
    if _is_missing(value):
        return _DASH
    if column in _PERCENT_COLUMNS:
        return f"{100.0 * float(value):.1f}%"
    if column in _P_COLUMNS:
        v = float(value)
        return "<0.001" if v < 0.001 else f"{v:.3f}"
    if isinstance(value, (float, np.floating)):
        return f"{float(value):g}"
    return str(value).replace("|", "\\|")


def format_markdown(table: pd.DataFrame) -> str:
    """GitHub-markdown rendering of a table from this module.

    Rates and CI bounds print as percentages with one decimal; ci_low/ci_high merge into one
    "95% CI" column; p-values print with three decimals ("<0.001" below); empty bins (n = 0)
    and NA cells print "—", never "nan".
    """
    columns = list(table.columns)
    merge_ci = "ci_low" in columns and "ci_high" in columns
    header = [c for c in columns if not (merge_ci and c == "ci_high")]
    header_names = ["95% CI" if (merge_ci and c == "ci_low") else c for c in header]
    lines = [
        "| " + " | ".join(header_names) + " |",
        "| " + " | ".join("---" for _ in header) + " |",
    ]
    for rec in table.to_dict("records"):
        empty_bin = "n" in rec and not _is_missing(rec["n"]) and int(rec["n"]) == 0
        cells = []
        for c in header:
            if empty_bin and c in _PERCENT_COLUMNS:
                cells.append(_DASH)
            elif merge_ci and c == "ci_low":
                lo, hi = rec["ci_low"], rec["ci_high"]
                if _is_missing(lo) or _is_missing(hi):
                    cells.append(_DASH)
                else:
                    cells.append(f"{100.0 * float(lo):.1f}–{100.0 * float(hi):.1f}%")
            else:
                cells.append(_cell(c, rec[c]))
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"
