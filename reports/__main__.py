"""``python -m reports DIR [DIR ...] [--out OUT] [--format md,html]``: a report from records only.

DIR may be a sweep directory, a single run directory or a directory with training logs; several
are merged. Writes into OUT (default ``DIR/report`` for one DIR, else ``./report``)::

    report.md  report.html          the report (HTML self-contained: figures inline)
    figures/*.png  figures/*.svg    figures (and figures/replay_*.gif)
    tables/*.csv  tables/*.tex      tables: raw numbers (CSV), formatted cells (LaTeX booktabs)

Exit codes: 0 report written; 2 nothing to report (a DIR that does not exist or holds no records
or logs, every record refused, bad arguments). Problems that leave something to report (a job
that failed, records of another schema version, a broken training log) are printed as
``warning:`` lines and listed in the report.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from reports.load import NothingToReport, load_dirs

FORMATS = ("md", "html")


def _formats(text: str) -> tuple[str, ...]:
    items = tuple(dict.fromkeys(s.strip().lower() for s in text.split(",") if s.strip()))
    bad = [s for s in items if s not in FORMATS]
    if bad or not items:
        raise argparse.ArgumentTypeError(f"formats must be a comma list of {', '.join(FORMATS)}; got {text!r}")
    return items


def _size(text: str) -> tuple[int, int]:
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected WIDTHxHEIGHT, e.g. 320x240; got {text!r}") from None
    if not (16 <= w <= 4096 and 16 <= h <= 4096):
        raise argparse.ArgumentTypeError(f"size out of range [16, 4096]: {text!r}")
    return (w, h)


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="python -m reports",
        description="Evaluation report (tables, figures, trajectories) from trial records, sweep "
        "directories and BGS training logs. Reads records only; never re-runs anything.",
    )
    p.add_argument("dirs", nargs="+", type=Path, metavar="DIR", help="sweep, run or training-log directory")
    p.add_argument("--out", type=Path, default=None, help="output directory (default DIR/report for one DIR, else ./report)")
    p.add_argument("--format", type=_formats, default=FORMATS, help="comma list of md,html (default both)")
    p.add_argument("--gifs", action=argparse.BooleanOptionalAction, default=None,
                   help="render GIF replays of the selected trials (default: when trajectories exist)")
    p.add_argument("--max-gifs", type=int, default=4, help="at most this many GIFs (default 4)")
    p.add_argument("--gif-size", type=_size, default=(320, 240), help="GIF frame size WxH (default 320x240)")
    p.add_argument("--gif-stride", type=int, default=2, help="render every N-th control tick (default 2)")
    p.add_argument("--traj", action="append", default=[], metavar="JOB:TRIAL",
                   help="trial to draw (repeatable): JOB is a controller name or part of the job path, "
                   "e.g. sqp/mechanical/sim:3 (default: first caught and first missed per controller)")
    p.add_argument("--unpaired-test", choices=("fisher", "barnard"), default="fisher",
                   help="exact test for samples without shared throws (default fisher)")
    p.add_argument("--reference", default="sqp",
                   help="controller drawn as the reference line on the training curves (default sqp)")
    p.add_argument("--train-x", choices=("iteration", "episodes"), default="iteration",
                   help="x axis of the training curves (default iteration)")
    return p


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    if args.gif_stride < 1:
        print("error: --gif-stride must be >= 1", file=sys.stderr)
        return 2
    out = args.out if args.out is not None else (args.dirs[0] / "report" if len(args.dirs) == 1 else Path("report"))
    try:
        data = load_dirs(args.dirs, exclude=out)
    except NothingToReport as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2

    import matplotlib

    matplotlib.use("Agg")
    from reports.build import Options, build_report

    opts = Options(
        formats=args.format, gifs=args.gifs, max_gifs=args.max_gifs, gif_stride=args.gif_stride,
        gif_size=args.gif_size, traj=tuple(args.traj), unpaired_method=args.unpaired_test,
        reference=args.reference, train_x=args.train_x,
    )
    res = build_report(data, out, opts)
    for line in res.problems:
        print(f"warning: {line}", file=sys.stderr)
    for inc in data.incomplete:
        print(f"warning: job {inc.job} did not complete ({inc.status}); its finished trials are reported",
              file=sys.stderr)  # fmt: skip
    print(f"report: {', '.join(str(f) for f in res.files)}  ({len(res.figures)} figures, {len(res.gifs)} GIFs)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
