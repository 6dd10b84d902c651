# @package controller
# Tuned by python -m harness.tune; backend=sim, episodes=104, eval_catch_rate=1.0, eval_n=20, eval_seed=12000, iteration=2, strategy=bgs, thrower=mechanical, tunable=sqp, tune_seed=2000
name: sqp_bgs_tuned
w_p: 46.06252922046326
w_v: 0.702849075172491
lam: 2.471532935545346
v_c: 0.4244377613067627
command_lead_s: 0.0
replan_stop_s: 0.10895705580711364
