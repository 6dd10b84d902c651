# Top-level config of `python -m harness`. Pick groups on the command line:
#   python -m harness controller=sqp thrower=slow backend=sim trials=200 seed=0
defaults:
  - base_config
  - controller: sqp
  - thrower: mechanical
  - backend: sim
  - ball: lacrosse
  - override hydra/help: agile_catch   # conf/hydra/help/agile_catch.yaml: `agile-catch --help`
  - _self_

trials: 20              # number of throws (trial indices start_trial .. start_trial+trials-1)
seed: 0                 # base seed: the throw ledger depends only on (seed, thrower, trial)
start_trial: 0
save_trajectories: false  # store per-trial joint/head/ball paths in trajectories/*.npz
progress: true          # progress bar
sweep_name: sweep       # multirun directory: multirun/<sweep_name>

predictor:
  model: ballistic      # the controllers' ball predictor: ballistic (paper) | drag

# Sequential stopping, the `stop:` block (harness/sequential.py: anytime-valid confidence
# sequences, so a run may look after every throw and stop at any time without losing coverage).
# Off by default; `trials` stays the cap. Run-size keys like `trials`: not in the config hash or
# the run directory, so a stopped run resumes in place with a larger `trials` or other stop keys.
# The defaults live in StopConfig (schema: harness/config.py RootSchema.stop); the keys:
#   stop.halfwidth=0.03     stop once the catch rate's CS is narrower than +-0.03; [0, 0.5), 0 = off
#   stop.paired=DIR         run dir of another controller on the same throws (or a sweep holding
#                           exactly one such run): stop once the paired comparison is decided; "" = off
#   stop.margin=0.05        with paired: also stop once |rate difference| < margin is shown; [0, 1), 0 = off
#   stop.alpha=0.05         1 - alpha = coverage over every trial count at once; (0, 0.5]
#   stop.min_trials=0       never stop before this many counted (reachable) throws; >= 0
#   stop.check_every=1      look every this many finished throws; >= 1
#   stop.concentration=10   c of the CS's Beta mixture (pseudo-trials); > 0

loop:
  time_limit_s: 1.6
  latency_mode: measured  # measured | modelled (bit-reproducible)
  modelled_latency_s: 0.001
  catch_source: truth     # truth (sim ground truth) | proximity (sensor)
  floor_stop_s: 0.1

hydra:
  job:
    name: agile-catch   # job name (SLURM); the job's log is <run dir>/_run.log (job_logging below)
    config:
      override_dirname:
        exclude_keys: [controller, thrower, backend, seed, trials, progress, start_trial,
                       save_trajectories, sweep_name, hydra.launcher, hydra/launcher,
                       hydra.launcher.n_jobs, experiment, +experiment, stop.halfwidth, stop.paired,
                       stop.margin, stop.alpha, stop.min_trials, stop.check_every, stop.concentration]
  # Run directory: <controller>/<thrower>/<backend>/seed<N>/ + one key=value segment per other
  # override (Hive style: pyarrow/DuckDB read them as columns) + the leaf "run" (resolver
  # overrides_path, harness/sweep.py): no run directory lies inside another. trials/start_trial
  # are not part of it, so shards of one run share a directory.
  run:
    dir: outputs/${hydra:runtime.choices.controller}/${hydra:runtime.choices.thrower}/${hydra:runtime.choices.backend}/seed${seed}/${overrides_path:${hydra:overrides.task},${hydra:job.config.override_dirname.exclude_keys}}
  sweep:
    dir: multirun/${sweep_name}
    subdir: ${hydra:runtime.choices.controller}/${hydra:runtime.choices.thrower}/${hydra:runtime.choices.backend}/seed${seed}/${overrides_path:${hydra:overrides.task},${hydra:job.config.override_dirname.exclude_keys}}
  output_subdir: null   # .hydra/ is written by harness.run once a start is accepted (a refused one changes nothing)
  job_logging:
    handlers:
      file:
        filename: ${hydra.runtime.output_dir}/_run.log   # "_": not a table for pyarrow/DuckDB
  callbacks:
    preflight:
      _target_: harness.run.PreflightCallback
    aggregate_sweep:
      _target_: harness.sweep_callback.AggregateSweepCallback
