"""reff_reward_ros: :mod:`reward_node`, the reward core of reff_reward on ROS topics."""
