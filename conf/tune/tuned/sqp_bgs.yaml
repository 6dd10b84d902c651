# @package controller
# Tuned by python -m harness.tune; backend=sim, episodes=520, eval_catch_rate=0.93, eval_n=100, eval_seed=12000, iteration=5, strategy=bgs, thrower=mechanical, tunable=sqp, tune_seed=2000
name: sqp_bgs_tuned
w_p: 70.77968897867497
w_v: 2.0722254634415664
lam: 1.6617773169566414
v_c: 0.6583017110824585
command_lead_s: 0.0
replan_stop_s: 0.085
cradle_t_s: 0.296717131081387
cradle_k_v: 21.896969888039777
