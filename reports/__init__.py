"""Evaluation reports from records only: ``python -m reports DIR [DIR ...] [--out OUT]``.

Reads trial records (``harness.records``), sweep job directories (``harness.sweep.collect``) and
BGS training logs (:mod:`harness.training_log`); never re-runs anything. Depends on ``harness``
only (records, stats, sweep, protocols, robot), never on controllers/sim/hardware: the GIF
replays use whatever ``trace_renderer`` a plugin registered (:mod:`harness.plugins`; the sim
plugin's PyBullet replay).

Modules
    __main__        the CLI (argument parsing, exit codes)
    load            find and read runs, sweeps and training logs; controller/condition labels
    tables          table builders on harness.stats; CSV / LaTeX / Markdown writers
    figures         the paper's figures (catch rate vs speed / yaw, left/right, latency, training)
    trajectories    trial selection and top-down / side views of ball and head paths
    training_log    the training-log format (the training code writes it) and its reader
    document        the report's blocks, rendered to report.md and a self-contained report.html
    build           puts it all together (``build_report``)
"""
