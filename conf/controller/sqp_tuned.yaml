# SQP with the cost weights, timing and cradle tuned on the credible world by CMA-ES
# (conf/tune/tuned/sqp_cma.yaml, made by `python -m harness.tune tune=sqp_cma`: docs/tuning.md).
# The same as `controller=sqp +tune/tuned=sqp_cma`, as one option so sweeps list it as a row
# (e.g. +experiment=paper: controller=...,sqp,sqp_tuned,...).
defaults:
  - sqp
  - /tune/tuned/sqp_cma@_here_
  - _self_
name: sqp_tuned   # the option the user typed (the tuned file alone, +tune/tuned=sqp_cma, names it sqp_cma_tuned)
