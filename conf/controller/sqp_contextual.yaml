# Contextual SQP (paper Sec. 6): a context policy trained by `python -m harness.tune
# tune=contextual_sqp` picks SQP/cradle parameters once per throw from the early ball state.
# Schema: controllers.sqp.contextual.ContextualSQPConfig; the SQP underneath is conf/controller/sqp.yaml
# (override as controller.sqp.<field>).
defaults:
  - /_schema/controller/sqp_contextual@_here_
  - /controller@sqp: sqp
  - _self_
name: sqp_contextual
checkpoint: conf/tune/tuned/contextual_sqp.json   # the tuner's best.json (committed short-budget run)
