# Top-level config of `python -m harness.tune` (blackbox tuning of a controller; docs/tuning.md).
# The world is conf/config.yaml's groups; the `tune:` node (schema harness.tune.config.TuneConfig,
# errors name tune.<field>) comes from a preset in conf/tune/: python -m harness.tune tune=sqp_cma.
# Re-running the same command resumes from the run dir's state.npz; tune.iterations /
# max_episodes / n_workers / workers / ray_address / checkpoint_every may change between chunks.
defaults:
  - base_tune_config
  - controller: sqp
  - thrower: mechanical
  - backend: sim
  - ball: lacrosse
  - _self_
  - tune: sqp_cma
  - override hydra/help: agile_tune   # conf/hydra/help/agile_tune.yaml: public groups only

seed: 0                 # unused by tuning (tune.seed picks the ledgers)
progress: true          # a bar over the iterations on stderr (the log lines print above it)

predictor:
  model: ballistic

loop:
  time_limit_s: 1.6
  latency_mode: modelled  # bit-reproducible rollouts (same candidate + throw -> same objective)
  modelled_latency_s: 0.001
  catch_source: truth
  floor_stop_s: 0.1

hydra:
  job:
    config:
      override_dirname:
        exclude_keys: [tune, controller, thrower, backend, tune.iterations, tune.max_episodes,
                       tune.n_workers, tune.workers, tune.ray_address, tune.checkpoint_every, progress]
  run:
    dir: outputs/tune/${hydra:runtime.choices.tune}/${thrower.name}/${backend.name}/seed${tune.seed}/${hydra:job.override_dirname}
