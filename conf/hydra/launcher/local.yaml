# The SLURM preset's job shape on this machine: every sweep job in its own process through
# submitit's local executor (pip install ".[cluster]"), logs in <sweep dir>/.submitit/. A dress
# rehearsal of hydra/launcher=slurm (same plugin, same pickling of the job), and what
# tests/test_submitit.py runs. For speed on one machine, hydra/launcher=joblib is the better pick.
#   agile-catch -m hydra/launcher=local controller=hold thrower=mechanical,slow trials=2
defaults:
  - submitit_local

timeout_min: 60
cpus_per_task: 1
tasks_per_node: 1
nodes: 1
