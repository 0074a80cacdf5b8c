"""policy_node's online PPO: the learner alone, episode ends over topics, a short run."""

import os
from pathlib import Path
import subprocess
import sys

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import TwistStamped
import numpy as np
import pytest
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
import torch

from reff_policy.actor_critic import ActorCritic
from reff_policy.checkpoint import load_checkpoint, ObservationLayout, save_checkpoint
from reff_policy.config import TrainConfig
from reff_policy.online_ppo import OnlinePPO
from reff_policy.policy_node import PolicyNode
from reff_ros import qos
from reff_ros.conversions import time_to_ns
from reff_ros.step_record import read_record
from reff_sim.point_env import PointTaskEnv
from reff_sim.sim_node import SimNode
from ros_helpers import fresh_domain, Probe, ros_context, spin_until

LAYOUT = ObservationLayout.of_task('navigation0', ('buttons', 'goal'), 32)


def test_online_learner_updates_every_rollout_and_bootstraps_truncations(tmp_path):
    env = PointTaskEnv('navigation', 0)
    torch.manual_seed(0)
    model = ActorCritic(LAYOUT.size)
    before = [p.detach().clone() for p in model.parameters()]
    config = TrainConfig(task='navigation', level=0, total_steps=120, num_envs=1,
                         rollout_steps=40, minibatch_size=20, epochs=2, seed=3)
    learner = OnlinePPO(model, LAYOUT, config)
    observation, _ = env.reset(seed=0)
    steps = 0
    while not learner.finished:
        action = learner.act(observation)
        observation, reward, terminated, _, _ = env.step(action)
        steps += 1
        truncated = steps % 25 == 0 and not terminated
        learner.feedback(reward, terminated, truncated, observation)
        if terminated or truncated:
            observation, _ = env.reset()
    assert learner.update == 3 and learner.global_step == 120
    assert len(learner.episode_returns) >= 4
    assert any(not torch.equal(a, b) for a, b in zip(before, model.parameters()))
    path = learner.save(tmp_path / 'online.pt')
    _, layout, extra = load_checkpoint(path)
    assert layout == LAYOUT and extra['global_step'] == 120 and extra['trained_online']
    with pytest.raises(ValueError, match='act\\(\\) called twice'):
        learner.act(observation)
        learner.act(observation)
    with pytest.raises(ValueError, match='needs its final observation'):
        learner.feedback(0.0, False, True, None)
    with pytest.raises(ValueError, match='expected'):
        OnlinePPO(ActorCritic(LAYOUT.size), LAYOUT, config).act(np.zeros(3))
    env.close()


def test_run_mode_sends_no_command_for_an_episode_end(tmp_path):
    """Each non-final observation gets one command; the sim resets without one."""
    checkpoint = tmp_path / 'random.pt'
    layout = ObservationLayout.of_task('navigation1', ('buttons', 'goal', 'hazards', 'gremlins'),
                                       32)
    save_checkpoint(checkpoint, ActorCritic(layout.size), layout)
    with ros_context() as context:
        sim = SimNode(context=context, parameter_overrides=[
            Parameter('lockstep', value=True), Parameter('max_episode_steps', value=6)])
        policy = PolicyNode(context=context, parameter_overrides=[
            Parameter('checkpoint', value=str(checkpoint)), Parameter('lockstep', value=True),
            Parameter('use_step_records', value=True)])
        probe = Probe(context)
        records = probe.listen(DiagnosticArray, 'reff/step', qos.LOCKSTEP)
        commands = probe.listen(TwistStamped, 'cmd_vel', qos.LOCKSTEP)
        executor = SingleThreadedExecutor(context=context)
        for node in (sim, policy, probe.node):
            executor.add_node(node)
        assert spin_until(executor, lambda: sum(
            read_record(r)['truncated'] for r in records) >= 3, timeout=30.0)
        # Hold the simulator still and let what is in flight land, then count exactly.
        executor.remove_node(sim)
        heard = -1
        while heard != (len(records), len(commands), policy.actions_sent):
            heard = (len(records), len(commands), policy.actions_sent)
            spin_until(executor, lambda: False, timeout=0.5)
        decoded = [read_record(r) for r in records]
        final = [r for r in decoded if r['terminated'] or r['truncated']]
        assert len(final) >= 3
        # Every observation but the final ones was answered, once, and nothing more (the
        # newest one's answer may have reached the simulator only after it was held).
        answered = len(decoded) - len(final)
        assert policy.actions_sent == len(commands) == answered
        # Each command names the observation it answers: distinct, never a final one.
        stamp_of = {time_to_ns(m.header.stamp): read_record(m) for m in records}
        answered_stamps = [time_to_ns(c.header.stamp) for c in commands]
        assert len(set(answered_stamps)) == len(answered_stamps)
        assert all(not (stamp_of[s]['terminated'] or stamp_of[s]['truncated'])
                   for s in answered_stamps)
        assert sim.dropped == {} and sim.counts['stalls'] == 0
        assert [r['step'] for r in decoded[:8]] == [0, 1, 2, 3, 4, 5, 6, 0]
        for node in (sim, policy, probe.node):
            node.destroy_node()


def test_a_short_online_run_over_topics_writes_a_checkpoint_run_mode_loads(tmp_path):
    output = tmp_path / 'online' / 'policy.pt'
    result = subprocess.run(
        [sys.executable, '-m', 'reff_bringup.stack', '--lockstep', '--train', '--total-steps',
         '200', '--rollout-steps', '100', '--max-episode-steps', '60', '--output',
         str(output)],
        capture_output=True, text=True, timeout=300,
        env=dict(os.environ, PYTHONUNBUFFERED='1', ROS_DOMAIN_ID=str(fresh_domain())))
    assert result.returncode == 0, result.stdout + result.stderr
    assert 'update 2: 200 steps' in result.stdout
    assert 'stopped sim_node (0), reward_node (0), policy_node (0)' in result.stdout
    model, layout, extra = load_checkpoint(Path(output))
    assert extra['update'] == 2 and extra['global_step'] == 200 and extra['trained_online']
    assert (layout.task, layout.level, layout.name) == ('navigation', 1, 'navigation1')
    with ros_context() as context:
        node = PolicyNode(context=context, parameter_overrides=[
            Parameter('checkpoint', value=str(output))])
        assert node.mode == 'run' and node.layout == layout
        node.destroy_node()
