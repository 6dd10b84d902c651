# @package controller
# Tuned by python -m harness.tune; backend=sim, episodes=208, eval_catch_rate=0.88, eval_n=50, eval_seed=12000, iteration=3, strategy=cma, thrower=mechanical, tunable=hybrid, tune_seed=2000
name: hybrid_tuned
switch_rule: time
cradle_on: contact
switch_time_s: 0.003541246441821594
cradle_lead_s: 0.0491035650353719
