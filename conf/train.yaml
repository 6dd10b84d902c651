# Top-level config of `python -m harness.train` (BGS training). Same groups as conf/config.yaml:
#   python -m harness.train controller=bgs backend=sim thrower=mechanical
# Schema: harness.train.TrainConfig (errors name train.<field>). Re-running the same command
# resumes from the run dir's state.npz; train.iterations / max_episodes / n_workers / workers /
# ray_address / export_path / checkpoint_every may change between chunks (they are not part of the run dir name).
defaults:
  - base_train_config
  - controller: bgs
  - thrower: mechanical
  - backend: sim
  - ball: lacrosse
  - _self_
  - override hydra/help: agile_train   # conf/hydra/help/agile_train.yaml: public groups only

seed: 0                 # unused by training (train.seed picks the ledgers)
progress: true          # a bar over the BGS iterations on stderr (the log lines print above it)

predictor:
  model: ballistic      # what the policy's ball image is built with (the controller's default)

loop:
  time_limit_s: 1.6
  latency_mode: modelled  # bit-reproducible rollouts (same theta + trial -> same reward)
  modelled_latency_s: 0.001
  catch_source: truth
  floor_stop_s: 0.1

train:
  # BGS (controllers/bgs/optimizer.py)
  sigma: 0.005
  step_size: 0.001
  optimizer: adam
  num_directions: 16
  top_k: 8
  orthogonal: true
  ranking: abs_diff
  reward_norm: std
  seed: 1000              # training ledger (seed 1000) + BGS key; eval ledger = seed + eval_seed_offset
  # schedule
  iterations: 300
  throws_per_direction: 1
  eval_every: 10
  eval_trials: 100
  eval_seed_offset: 10000
  checkpoint_every: 2
  max_episodes: 300000    # training + evaluation rollouts in PyBullet
  common_random_numbers: true   # false for fine-tuning (a real robot cannot replay a throw)
  phase: sim
  # execution
  workers: local          # local (spawn pool) | ray (pip install -e .[ray])
  n_workers: 2            # 0 = in-process
  ray_address: ""         # workers=ray: "" starts a local Ray; an address (or auto) joins an existing cluster
  # init / output
  init_checkpoint: ""     # a controller .npz to start from (fine-tuning)
  init_out_scale: 0.01
  export_path: ""         # e.g. controllers/bgs/checkpoints/bgs_sim.npz
  reward:
    kind: sim
  pretrain:               # kinematic JAX pre-training stage (controllers/bgs/pretrain.py), 0 = off
    method: grad
    iterations: 3000       # ~5-8 min on 2 CPU cores

hydra:
  job:
    config:
      override_dirname:
        exclude_keys: [controller, thrower, backend, train.iterations, train.max_episodes,
                       train.n_workers, train.workers, train.ray_address, train.export_path, train.checkpoint_every,
                       progress]
  run:
    dir: outputs/train/${thrower.name}/${backend.name}/seed${train.seed}/${hydra:job.override_dirname}
