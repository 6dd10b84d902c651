# `agile-catch --help` (= `python -m harness --help`): Hydra's help template for this app.
# `--hydra-help` still shows Hydra's own flags; `--cfg job` prints the whole composed config.
# ${public_config_groups:} (harness/cli_help.py) is Hydra's $APP_CONFIG_GROUPS without the private
# _schema/... groups the plugins register their schemas in.
app_name: agile-catch

header: |
  ${hydra.help.app_name}: run catching trials of a controller against a throw distribution
  (PyBullet or hardware backend), record every trial, and summarise catch rates with
  Clopper-Pearson 95% intervals (after Abeyruwan et al., L4DC 2023). Same as `python -m harness`.

  Usage:
    agile-catch [KEY=VALUE ...]                 one run (outputs/<controller>/<thrower>/...)
    agile-catch -m KEY=A,B [KEY=VALUE ...]      a sweep (multirun/<sweep_name>/...)

  Examples:
    agile-catch controller=hold trials=2
    agile-catch controller=sqp thrower=slow trials=200
    agile-catch -m controller=hold,sqp thrower=mechanical,slow hydra/launcher=joblib
    agile-catch -m +experiment=paper hydra/launcher=slurm hydra.launcher.partition=NAME
    agile-catch-plan                            how many throws to run (interval width, McNemar power)

  Re-running the same command resumes: finished trials are read back, never recomputed.

footer: |
  Main keys: trials (20), seed (0), start_trial (0), sweep_name (sweep), progress (true),
  save_trajectories (false), predictor.model (ballistic|drag), loop.latency_mode
  (measured|modelled), backend.gui (watch a trial), backend.physics_rate_hz (600).
  Launchers: hydra/launcher=joblib (this machine), slurm, submitit_local (cluster extra).
  Print the composed config: agile-catch --cfg job [overrides]. Hydra's own flags:
  --hydra-help. Tab completion: eval "$$(agile-catch -sc install=bash)".
  Full reference: README.md (Configuration reference).

template: |
  ${hydra.help.header}
  == Configuration groups ==
  Compose your configuration from those groups (group=option)

  ${public_config_groups:}

  ${hydra.help.footer}
