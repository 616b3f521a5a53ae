"""The ROS 2 side (rclpy).

* :mod:`.node` — the live ``mos_monitor`` node over the shared pipeline;
* :mod:`.rosconfig` — the command line and parameters, read by rcl for the node, ``replay``,
  ``play`` and ``fsr`` alike;
* :mod:`.play` — a bag published onto the ROS graph in real time.
"""
