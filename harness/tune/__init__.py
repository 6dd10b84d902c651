"""Blackbox tuning of any controller: ``python -m harness.tune`` (docs/tuning.md).

* :mod:`.strategies` — BGS (:mod:`.bgs`) and CMA-ES behind one ask/tell interface;
* :mod:`.space` — parameter spaces (bounded boxes with log scales, unbounded vectors);
* :mod:`.tunable` — the ``Tunable`` protocol (adapters live with the controllers they tune);
* :mod:`.evaluator` — rollouts over worker pools (in-process, spawn processes, Ray), throws;
* :mod:`.tuner` — the resumable loop; :mod:`.checkpoint` — its atomic state;
* :mod:`.objectives` — what a run maximises; :mod:`.config` — the ``tune.*`` schema.

``python -m harness.train`` is the BGS-policy case of :func:`.tuner.run_tuner`.
"""
