# @package controller
# Tuned by python -m harness.tune; backend=sim, episodes=156, eval_catch_rate=0.2, eval_n=20, eval_seed=12000, iteration=4, strategy=cma, thrower=mechanical, tunable=hybrid, tune_seed=2000
name: hybrid_tuned
switch_rule: either
switch_time_s: 0.007588983336751235
switch_distance_m: 0.6713435114304205
