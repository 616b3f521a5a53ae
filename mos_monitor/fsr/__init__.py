"""Feasible stability regions as a tool: optimal-control checks, sensitivity, step thresholds.

The analytic boundaries live in the model core (:mod:`mos_monitor.model.fsr`); this subpackage
holds what checks and uses them: the linear-program solver (:mod:`.ocp`), the studies built on
it (:mod:`.study`), the figures (:mod:`.figures`) and the ``fsr`` command (:mod:`.cli`).
"""
