# The hybrid with its hand-overs tuned on the credible world by CMA-ES (conf/tune/tuned/hybrid_switch.yaml,
# made by `python -m harness.tune tune=hybrid_switch`: docs/tuning.md). The same as
# `controller=hybrid +tune/tuned=hybrid_switch`, as one option so sweeps list it as a row.
defaults:
  - hybrid
  - /tune/tuned/hybrid_switch@_here_
  - _self_
