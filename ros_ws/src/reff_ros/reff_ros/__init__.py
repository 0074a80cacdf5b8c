"""
reff_ros: the ROS glue every reff node uses, and nothing node-specific.

:mod:`qos` (the QoS profiles), :mod:`conversions` (messages to and from arrays and
core types), :mod:`step_record` (the ``reff/step`` record's codec), :mod:`lockstep`
(the stamped step protocol), :mod:`stamp_groups` (messages grouped by stamp),
:mod:`markers` (world and graph markers from plain arrays), :mod:`node_runner` (a
node's process: loopback discovery, signals, executors, dying with its launcher).
"""
