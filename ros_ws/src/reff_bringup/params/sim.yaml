# The simulated stack (navigation1), for `--ros-args --params-file sim.yaml` on each node or
# `ros2 launch reff_bringup reff_stack.launch.py params_file:=.../sim.yaml`. Every parameter
# the nodes declare, at its declared default, except where reff_stack sets another (marked).
# Under the launch file its arguments (task, level, seed, rate, lockstep, checkpoint,
# executor, training) win over this file. A node reads only its own section; keys a node does
# not declare would be ignored silently, so tests/test_bringup.py checks each against the node.
sim_node:
  ros__parameters:
    executor: events                   # or single_threaded (docs/nodes.md, Executors)
    task: navigation                   # navigation, building or fading
    level: 1
    seed: 0
    rate: 50.0                         # steps per second of wall time when not in lockstep
    robot_model: upstream              # upstream or first_order; a checkpoint's own under reff_stack
    lidar_type: pseudo                 # pseudo or natural
    num_bins: 32
    max_dist: 3.0                      # LiDAR range, m
    reward_mode: sparse                # sparse or dense
    cost_coefficient: 1.0              # off the reward per step with a cost (0.1: our earlier)
    fade_mode: render                  # fading tasks: render or lidar
    layout_mode: upstream              # upstream or unshrunk
    lockstep: false                    # one step per answered observation
    max_episode_steps: 1000
    base_frame_id: base_link
    scan_frame_id: base_scan
    imu_frame_id: imu_link
    odom_frame_id: odom
    session: ''                        # '' names it 's'; each start adds a random part
    stall_timeout: 2.0                 # lockstep: s without a command before re-publishing
    startup_timeout: 30.0              # lockstep: the same for a session's first observation
    cmd_vel_stamped: false

reward_node:
  ros__parameters:
    executor: events
    categories: [buttons, goal, hazards, gremlins]   # the task's (navigation1's here)
    goal_category: goal
    tau: 0.1
    alpha: 10.0
    beta: 5.0
    max_dist: 3.0                      # reff_stack: the simulator's LiDAR range
    num_bins: 0                        # 0 keeps every beam
    sync_timeout: 0.5
    max_beams: 10000
    use_step_records: true             # reff_stack: episode starts from sim_node's records
    session: ''                        # '' follows the first step record's session
    reliable: false                    # reff_stack: true in lockstep
    compute_kappa: true
    publish_graph: true
    graph_rate: 5.0
    zero_is_invalid: true
    restart_jump: 1.0
    odom_topic: odom
    odom_tolerance: 0.1
    odom_history: 2.0
    laser_x: 0.0
    laser_y: 0.0
    laser_yaw: 0.0

policy_node:
  ros__parameters:
    executor: events
    checkpoint: ''                     # required: give it with -p checkpoint:=PATH
    categories: ['']                   # [''] takes the checkpoint's
    reliable: false
    lockstep: false                    # reff_stack: as sim_node's
    session: ''
    use_step_records: true             # reff_stack: no command for an episode's last step
    mode: run                          # run or train; the rest is read in train mode only
    output: runs/online/policy.pt
    total_steps: 100000
    rollout_steps: 2048
    minibatch_size: 512
    epochs: 4
    learning_rate: 0.0001
    seed: 1
    alpha: 10.0
    use_r_int: true
    checkpoint_every: 1
