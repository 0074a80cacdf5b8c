"""
reff_bags: record, replay, recover and evaluate rosbag2 MCAP bags of the reff stack.

ROS-free: :mod:`message_definitions` (schema text, type hashes),
:mod:`rosbag2_metadata` (metadata.yaml v9, QoS text), :mod:`bag_writer`,
:mod:`mcap_scan` (damage-tolerant MCAP reading), :mod:`bag_reader`,
:mod:`bag_recovery` and :mod:`scan_trace` (the reward over a LaserScan topic).
Offline evaluation (message packages, no rclpy): :mod:`bag_traces` (a run's step
traces and scans), :mod:`bag_metrics` (its figures, recorded or re-scored),
:mod:`bag_report` (report.json, report.md, PNG figures), :mod:`bag_evaluation` (the
``reff_bag_evaluate`` command) and :mod:`run_figures`. Nodes: :mod:`recorder_node`
and :mod:`player_node`.
"""
