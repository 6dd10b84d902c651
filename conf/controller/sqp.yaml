# The paper's whole-body SQP catcher (asynchronous re-planning + cradling).
# Schema: controllers.sqp.SQPConfig (every field below; validate() names controller.<field>).
# The composition root adds robot=load_robot() and predictor=Predictor(...) when instantiating.
defaults:
  - base_sqp
  - _self_
_target_: controllers.sqp.SQPController
name: sqp
# -- the OCP ------------------------------------------------------------------------------
n_stages: 1            # N bang-off stages (paper default: 1)
eps_p_m: 0.02          # hard catch-position tolerance, m
eps_r_deg: 10.0        # hard catch-orientation tolerance, deg
v_c: 0.5               # m/s catching speed along head y (terminal cost and cradle)
w_p: 50.0              # soft pose weight
w_v: 1.0               # soft terminal-velocity weight
lam: 2.0               # time weight lambda
dt_min_s: 0.001        # shortest stage, s
horizon_max_s: 1.5     # latest catch after the plan start, s
vel_scale: 1.0         # fraction of the URDF velocity limits used by plans
acc_scale: 1.0         # fraction of robot.yaml's acceleration limits (qdd_a)
q_margin: 0.02         # rad | m kept from every position limit
# -- solver -------------------------------------------------------------------------------
solver: sqp            # sqp (sqpmethod, compiled C) | ipopt (reference) | fatrop
qpsol: auto            # auto: daqp with the exact Hessian (N=1), qpoases with Gauss-Newton (N>1)
hessian: auto          # auto: exact + eigen-clip at N=1, Gauss-Newton at N>1
max_iter: 40
max_iter_ls: 20        # line-search steps (CasADi's default 3 stalls)
tol: 1.0e-06           # optimality (dual) tolerance; primal tolerance = feas_tol / 100
feas_tol: 1.0e-06      # max constraint violation of a usable plan
max_wall_s: 0.01       # per-solve wall cap (latency_mode=measured only)
compile: true          # generate + compile the NLP functions (cached by hash in $AGILE_CACHE)
cache_dir: ""
mode_offset_m: 0.10    # |head y - rail| pinned in the left/right multi-start solves, m
# -- asynchronous re-planning -----------------------------------------------------------------
async_mode: simulated  # simulated (deterministic, sim) | thread (hardware)
latency_mode: modelled # modelled (fixed modelled_solve_s, bit-reproducible) | measured | paper (drawn, replays)
modelled_solve_s: 0.005
plan_lookahead_s: 0.010  # measured mode: plans start this far ahead; a slower solve is late
paper_solve_mean_s: 0.043046  # paper mode: solve times drawn from the paper's 43.0 +- 21.3 ms
paper_solve_std_s: 0.021255
paper_solve_min_s: 0.010  # paper mode: truncation floor of the draws, s (assumption)
paper_lookahead_s: 0.085  # paper mode: plans start this far ahead (mean + 2 std); a slower draw is late
replan_period_s: 0.0   # 0: re-plan at every new ball estimate
replan_stop_s: 0.10    # no re-plans this close to t_f, s
min_measurements: 5    # ball measurements before the first plan
min_approach_speed: 1.0  # m/s toward the robot before planning
command_lead_s: 0.0    # command the plan at obs.t + lead (PD lag pre-compensation)
# -- cradling -----------------------------------------------------------------------------------
cradle_t_s: 0.3        # slow-down time t_s, s
cradle_k_v: 20.0       # 1/s
cradle_k_w: 20.0       # 1/s
cradle_damping: 0.05   # damped-least-squares mu
