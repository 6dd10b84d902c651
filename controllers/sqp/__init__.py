"""SQP catching controller (paper Secs. 2-3): problem, solvers, asynchronous planner, cradle.

* :mod:`controllers.sqp.problem` -- the NLP, defined once (stage dynamics, cost, constraints),
  the plan and its continuous-time decode.
* :mod:`controllers.sqp.solver` -- compiled sqpmethod (main), IPOPT (reference), fatrop;
  multi-start first plans and warm-started re-plans.
* :mod:`controllers.sqp.controller` -- :class:`SQPController`, asynchronous re-planning.
* :mod:`controllers.sqp.cradle` -- the post-catch cradling primitive.
* :mod:`controllers.sqp.config` -- :class:`SQPConfig`, the Hydra schema.
"""

from controllers.sqp.config import SQPConfig
from controllers.sqp.controller import SQPController

__all__ = ["SQPConfig", "SQPController"]
