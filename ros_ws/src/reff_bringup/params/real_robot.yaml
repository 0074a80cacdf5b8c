# reward_node on a real robot's LiDAR (docs/nodes.md, On a real robot): one category read
# from scan/obstacles, the goal from goal_point (geometry_msgs/PointStamped) in the scan frame
# or, with odometry, in the odometry's frame. Remaps cannot go in a parameter file:
#   ros2 run reff_reward_ros reward_node --ros-args --params-file real_robot.yaml \
#     -r scan/obstacles:=/scan
# Set laser_x / laser_y / laser_yaw to where the laser sits on the base (the odometry's
# child_frame_id) when the goal is given in the odometry's frame.
reward_node:
  ros__parameters:
    executor: events
    categories: [obstacles]
    goal_category: ''                  # the goal comes from goal_point, not from a scan
    max_dist: 3.0                      # m where a vicinity reaches 0 (0: each scan's range_max)
    num_bins: 0                        # every beam, whatever the LiDAR's count
    tau: 0.1
    alpha: 10.0
    beta: 5.0
    sync_timeout: 0.5
    max_beams: 10000
    use_step_records: false            # no simulator: no step records
    reliable: false                    # sensor-data QoS, as LiDAR drivers publish
    compute_kappa: true
    publish_graph: true
    graph_rate: 5.0
    zero_is_invalid: true              # drivers write 0.0 for no return
    restart_jump: 1.0                  # s a stamp may go back before it is a restart (bag loop)
    odom_topic: odom
    odom_tolerance: 0.1
    odom_history: 2.0
    laser_x: 0.0
    laser_y: 0.0
    laser_yaw: 0.0
