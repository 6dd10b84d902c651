# @package controller
# Tuned by python -m harness.tune; backend=sim, episodes=520, eval_catch_rate=0.97, eval_n=100, eval_seed=12000, iteration=5, strategy=cma, thrower=mechanical, tunable=sqp, tune_seed=2000
name: sqp_cma_tuned
w_p: 67.62748311563911
w_v: 0.6350911109722038
lam: 3.558475066284176
v_c: 1.7358993699615528
command_lead_s: 0.008307230869180398
replan_stop_s: 0.11005041340424182
cradle_t_s: 0.11934240218886169
cradle_k_v: 28.187291880400252
