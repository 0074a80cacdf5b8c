"""
reff_bringup: start the reff stack.

:mod:`stack` (``reff_stack``: sim_node, reward_node and policy_node as processes),
:mod:`demo` (``reff_demo``: the stack recorded, evaluated and drawn); the launch file
``launch/reff_stack.launch.py`` does what ``reff_stack`` does under ``ros2 launch``, and
``params/`` holds parameter files for the simulated stack and for a real robot's LiDAR.
"""
