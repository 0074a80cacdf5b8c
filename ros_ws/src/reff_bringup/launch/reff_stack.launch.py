"""
What ``reff_stack`` starts, for ``ros2 launch`` on a full ROS 2 install.

    ros2 launch reff_bringup reff_stack.launch.py [task:=navigation] [level:=1] [lockstep:=true]
        [checkpoint:=PATH] [executor:=single_threaded] [params_file:=PATH] ...

Starts sim_node (reff_sim), reward_node (reff_reward_ros) and policy_node
(reff_policy) with the parameters ``reff_stack`` gives them (``node_commands`` in
reff_bringup/stack.py): one session name for the three, the task's LiDAR
categories, the robot, fade and layout a given checkpoint was trained with, and
policy_node's online training with ``train:=true`` (needs ``lockstep:=true``).
Without a checkpoint it writes a randomly initialised policy from ``seed``, as reff_stack does.
``params_file`` (e.g. this package's params/sim.yaml) is applied first: the launch
arguments win for the parameters they set. ``reff_stack --duration`` has no
counterpart; stop the launch with Ctrl-C.
"""

import os
from pathlib import Path
import shutil
import tempfile

from launch import LaunchDescription
from launch.actions import (
    DeclareLaunchArgument, OpaqueFunction, RegisterEventHandler, Shutdown, TimerAction)
from launch.event_handlers import OnProcessIO, OnShutdown
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from reff_bringup.stack import READY_LINES, trained_setting, write_random_policy
from reff_reward.reward_settings import DEFAULTS
from reff_ros.lockstep import new_session
from reff_ros.node_runner import EXECUTORS, NODE_EXECUTOR, PARENT_PID_VARIABLE
from reff_sim.tasks import task_spec

READY_TIMEOUT = 300.0
"""Seconds to wait for sim_node and reward_node before starting policy_node anyway."""

ARGUMENTS = [
    ('task', 'navigation', 'navigation, building or fading'),
    ('level', '1', '0, 1 or 2'),
    ('seed', '0', "the simulator's first seed, the random policy's weights (no checkpoint) and, "
     'plus 1, online training'),
    ('rate', '50.0', 'sim steps per second (not in lockstep)'),
    ('lockstep', 'false', 'advance one step per policy command (no samples lost)'),
    ('checkpoint', '', 'policy checkpoint; a random policy if empty'),
    ('max_episode_steps', '0', "the simulator's time limit (0: the task's 1000)"),
    ('executor', NODE_EXECUTOR, "the nodes' executor: " + ' or '.join(EXECUTORS)),
    ('train', 'false', 'train the policy over the topics (needs lockstep:=true)'),
    ('total_steps', '100000', 'online training: transitions to learn from'),
    ('rollout_steps', '2048', 'online training: transitions per PPO update'),
    ('output', 'runs/online/policy.pt', 'online training: the checkpoint it writes'),
    ('no_r_int', 'false', 'online training on r_ext alone (plain PPO)'),
    ('params_file', '', 'a parameter file applied to the three nodes before the arguments'),
]


def _flag(text: str) -> bool:
    if text.lower() not in ('true', 'false'):
        raise ValueError(f'expected true or false, got {text!r}')
    return text.lower() == 'true'


def _training_parameters(value: dict, seed: int) -> dict:
    rollout = int(value['rollout_steps'])
    return {'mode': 'train', 'output': value['output'], 'total_steps': int(value['total_steps']),
            'rollout_steps': rollout, 'minibatch_size': min(rollout, 512),
            'use_r_int': not _flag(value['no_r_int']), 'seed': seed + 1}


def _nodes(context: object) -> list:
    value = {name: LaunchConfiguration(name).perform(context) for name, _, _ in ARGUMENTS}
    task, level, seed = value['task'], int(value['level']), int(value['seed'])
    lockstep, train = _flag(value['lockstep']), _flag(value['train'])
    if train and not lockstep:
        raise ValueError('train:=true needs lockstep:=true (one step per command, nothing lost)')
    spec = task_spec(task, level)
    actions = []
    trained = bool(value['checkpoint'])
    if trained:
        checkpoint = Path(value['checkpoint']).resolve()
    else:
        scratch = tempfile.mkdtemp(prefix='reff_launch_')
        checkpoint = write_random_policy(Path(scratch) / 'random_policy.pt', task, level, seed)
        actions.append(RegisterEventHandler(OnShutdown(
            on_shutdown=lambda event, context: shutil.rmtree(scratch, ignore_errors=True))))
    # One session name for the three: reward_node and policy_node follow the simulator
    # started with it, and no other.
    session = new_session()
    executor = value['executor']
    limit = int(value['max_episode_steps'])
    files = [value['params_file']] if value['params_file'] else []
    # As under reff_stack, each node ends with this process even when it is killed outright;
    # under a launch prefix the node's parent is the prefix's program, so it is not asked to.
    environment = ({} if LaunchConfiguration('launch-prefix', default='').perform(context)
                   else {PARENT_PID_VARIABLE: str(os.getpid())})

    def common() -> dict:
        # Like reff_stack, the launch stops when any node ends (training done included).
        return {'output': 'screen', 'additional_env': environment,
                'on_exit': [Shutdown(reason='a reff node exited')]}

    first = {
        'sim_node': Node(package='reff_sim', executable='sim_node', name='sim_node',
                         parameters=[*files, dict({
                             'executor': executor, 'task': task, 'level': level, 'seed': seed,
                             'rate': float(value['rate']), 'lockstep': lockstep,
                             'session': session},
                             **trained_setting(checkpoint, trained),
                             **({'max_episode_steps': limit} if limit else {}))],
                         **common()),
        'reward_node': Node(package='reff_reward_ros', executable='reward_node',
                            name='reward_node', parameters=[*files, {
                                'executor': executor, 'categories': list(spec.categories),
                                'use_step_records': True, 'reliable': lockstep,
                                'max_dist': DEFAULTS.max_dist, 'session': session}], **common()),
    }
    policy = Node(package='reff_policy', executable='policy_node', name='policy_node',
                  parameters=[*files, dict({
                      'executor': executor, 'checkpoint': str(checkpoint),
                      'lockstep': lockstep, 'use_step_records': True, 'session': session},
                      **(_training_parameters(value, seed) if train else {}))], **common())
    # The handlers first, so that they hear the nodes' first lines.
    return actions + _policy_once_up(first, policy) + list(first.values())


def _policy_once_up(first: dict, policy: object) -> list:
    """Start ``policy`` once ``first`` have logged their start-up lines, as reff_stack does.

    In lockstep nothing moves before the policy's first command, so no step goes by
    before the reward node listens (its first start compiles kernels). After
    READY_TIMEOUT seconds the policy starts anyway.
    """
    waiting = {name: READY_LINES[name] for name in first}
    started = []

    def start() -> list:
        if started:
            return []
        started.append(True)
        return [policy]

    def heard(name: str, event: object) -> list:
        text = waiting.get(name)
        if text is not None and text in event.text.decode(errors='replace'):
            del waiting[name]
        return [] if waiting else start()

    handlers = [RegisterEventHandler(OnProcessIO(
        target_action=node, on_stdout=lambda event, name=name: heard(name, event),
        on_stderr=lambda event, name=name: heard(name, event))) for name, node in first.items()]
    return handlers + [TimerAction(period=READY_TIMEOUT,
                                   actions=[OpaqueFunction(function=lambda context: start())])]


def generate_launch_description() -> LaunchDescription:
    """Return the launch description: the arguments, then the three nodes."""
    return LaunchDescription([
        *(DeclareLaunchArgument(name, default_value=default, description=text)
          for name, default, text in ARGUMENTS),
        OpaqueFunction(function=_nodes),
    ])
