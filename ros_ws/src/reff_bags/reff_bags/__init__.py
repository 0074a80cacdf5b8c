"""
reff_bags: record, replay, recover and evaluate rosbag2 MCAP bags of the reff stack.

ROS-free: :mod:`message_definitions` (schema text, type hashes),
:mod:`rosbag2_metadata` (metadata.yaml v9, QoS text), :mod:`bag_writer`,
:mod:`mcap_scan` (damage-tolerant MCAP reading), :mod:`bag_reader`,
:mod:`bag_recovery` and :mod:`bag_evaluation`. Nodes:
:mod:`recorder_node` and :mod:`player_node`.
"""
