# @package controller
# Tuned by python -m harness.tune; backend=sim, episodes=188, eval_catch_rate=1.0, eval_n=20, eval_seed=12000, iteration=4, strategy=cma, thrower=mechanical, tunable=sqp, tune_seed=2000
name: sqp_cma_tuned
w_p: 436.25411182270875
w_v: 0.04452817351372092
lam: 1.177663193426312
v_c: 1.4034665979571035
command_lead_s: 0.0006241466893176774
replan_stop_s: 0.12822840851886985
