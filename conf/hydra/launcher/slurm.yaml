# SLURM through Hydra's submitit plugin (pip install ".[cluster]"). One SLURM job per sweep
# job (controller x thrower x ... cell); its trials run one after another in that job, so it
# needs one core. From a login node, with the checkout (or the installed tool) on a shared
# filesystem:
#   agile-catch -m +experiment=paper hydra/launcher=slurm hydra.launcher.partition=<name>
# The launching process waits for every job, then aggregates the sweep (summary, McNemar).
# Each job's stdout/stderr: <sweep dir>/.submitit/<job id>/.
defaults:
  - submitit_slurm

timeout_min: 60           # per job; a paper cell (200 throws) needs ~0.3-1 min of one core plus ~5 s start-up
cpus_per_task: 1          # trials are sequential; PyBullet, CasADi and the policy use one core each
tasks_per_node: 1
nodes: 1
mem_gb: 2                 # measured peak RSS of a job: 0.38 GB (sqp), 0.46 GB (bgs), 5 trials, /usr/bin/time
array_parallelism: 256    # jobs of the array running at once
# Re-submitting a job that hit its time limit resumes it (finished trials are read back,
# never rerun), so a few requeues on timeout are safe.
max_num_timeout: 3
setup:                    # one thread per library: a job owns one core
  - export OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 MKL_NUM_THREADS=1
  - export XLA_FLAGS="--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1"
