"""mos_monitor: the adjusted dynamic margin of stability (Inkol & Vallis 2019), live and offline.

* :mod:`mos_monitor.model` — the model core, pure numpy (no ROS import).
* :mod:`mos_monitor.monitor` — the per-sample pipeline shared by the live node and the replay.
* :mod:`mos_monitor.settings` — the parameters of both, with units and ranges.
* ``node``, ``replay``, ``play``, ``simulate`` — the executables.
"""

__version__ = "0.1.0"
