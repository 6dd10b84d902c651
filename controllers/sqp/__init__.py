"""SQP catching controller (paper Secs. 2-3): problem, solvers, asynchronous planner.

* :mod:`controllers.sqp.stages` -- stage dynamics, the smooth Case-2 bound, the plan and its
  continuous-time decode; :mod:`controllers.sqp.ball_polynomial` -- the ball prediction as NLP
  parameters.
* :mod:`controllers.sqp.parameters` -- the static spec, the parameter layout, the cost weights;
  :mod:`controllers.sqp.problem` -- the NLP, defined once (cost, constraints).
* :mod:`controllers.sqp.codegen` -- generated C for the NLP functions, cached by hash;
  :mod:`controllers.sqp.solver` -- one compiled sqpmethod (main), IPOPT (reference) or fatrop
  instance; :mod:`controllers.sqp.results` -- its typed outcomes.
* :mod:`controllers.sqp.guesses` and :mod:`controllers.sqp.planner` -- initial guesses,
  reachability, multi-start first plans and warm-started re-plans.
* :mod:`controllers.sqp.controller` -- :class:`SQPController`, asynchronous re-planning
  (requests, latency models, solver thread: :mod:`controllers.sqp.replanning`), then the
  framework's cradle primitive (:mod:`harness.cradle`) after the planned catch.
* :mod:`controllers.sqp.config` -- :class:`SQPConfig`, the Hydra schema and the one source of
  every default.

Entry point ``agile_catching.plugins: sqp`` (pyproject.toml) -> :func:`register`.
"""

from controllers.sqp.config import SQPConfig
from controllers.sqp.controller import SQPController
from harness.plugins import CONTROLLER, Registry


def register(registry: Registry) -> None:
    """Add ``controller=sqp`` (schema :class:`SQPConfig`)."""
    registry.add(CONTROLLER, "sqp", target="controllers.sqp.SQPController", schema=SQPConfig)
    from controllers.sqp.contextual import ContextualSQPConfig  # per-throw parameters (harness.tune)

    registry.add(CONTROLLER, "sqp_contextual", target="controllers.sqp.contextual.ContextualSQPController",
                 schema=ContextualSQPConfig)


__all__ = ["SQPConfig", "SQPController", "register"]
