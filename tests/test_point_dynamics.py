"""The Point robot's dynamics against Safety-Gymnasium's, from its recorded traces.

tests/data/upstream_point_dynamics.csv holds upstream's figures for each constant
(throttle, steering) of the grid, recorded by bench/bench_point_dynamics.py --record (its
header says how); the figures and our traces come from that script's own functions, so the
test measures ours exactly as upstream's were measured.
"""

import importlib.util
import math
from pathlib import Path

import gymnasium
import numpy as np
import pytest

import reff_sim
from reff_sim.point_env import PointTaskEnv
from reff_sim.point_robot import PointRobot, PointRobotConfig, ROBOT_MODELS, upstream_step
from reff_sim.pybullet_world import PyBulletWorld

_BENCH = Path(__file__).resolve().parents[1] / 'bench' / 'bench_point_dynamics.py'
_spec = importlib.util.spec_from_file_location('bench_point_dynamics', _BENCH)
bench = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(bench)

UPSTREAM = bench.read_traces()
FIRST_ORDER = Path(__file__).resolve().parent / 'data' / 'first_order_point_dynamics.csv'
PAIRS = bench.pairs()


@pytest.fixture(scope='module')
def ours():
    """Return our default model's figures per grid pair, from upstream's start heading."""
    return [bench.figures(bench.drive_ours('upstream', a0, a1, yaw=row['start_yaw']))
            for (a0, a1), row in zip(PAIRS, UPSTREAM)]


def test_the_traces_cover_the_grid():
    assert [(row['throttle'], row['steering']) for row in UPSTREAM] == PAIRS
    assert {0.0, 0.03, 0.2, 0.5, 1.0} == {a0 for a0, _ in PAIRS}
    assert {0.0, 0.3, -0.3, 0.5, -0.5, 1.0} == {a1 for _, a1 in PAIRS}


@pytest.mark.parametrize('figure', bench.CHECKED)
def test_speed_and_yaw_rate_match_upstream_within_tolerance(ours, figure):
    misses = [(pair, round(mine[figure], 3), reference[figure])
              for pair, mine, reference in zip(PAIRS, ours, UPSTREAM)
              if abs(mine[figure] - reference[figure]) > bench.tolerance(reference[figure])]
    assert misses == []


def test_upstream_quirks_are_there(ours):
    by_pair = dict(zip(PAIRS, ours))
    # The force saturates at |a0| >= 0.05: 0.2 drives as fast as 1.0.
    assert by_pair[(0.2, 0.0)]['speed_1.5'] == pytest.approx(by_pair[(1.0, 0.0)]['speed_1.5'])
    assert by_pair[(1.0, 0.0)]['speed_1.5'] == pytest.approx(1.41, abs=0.01)
    assert by_pair[(0.03, 0.0)]['speed_1.5'] == pytest.approx(0.85, abs=0.01)
    # No sideways grip: full steering at full throttle skids and slows to 0.88 m/s.
    assert by_pair[(1.0, 1.0)]['speed_1.5'] == pytest.approx(0.88, abs=0.01)
    assert by_pair[(1.0, 1.0)]['velocimeter_y'] < -0.7
    # The yaw servo's dead zone: 0.78 rad/s at 0.3 (not 0.9), 3.0 at 1.0.
    assert by_pair[(0.0, 0.3)]['yaw_rate'] == pytest.approx(0.78, abs=0.03)
    assert by_pair[(0.0, 1.0)]['yaw_rate'] == pytest.approx(3.0, abs=0.01)


@pytest.mark.parametrize('figure', ['velocimeter_x', 'velocimeter_y', 'accelerometer_x'])
def test_velocimeter_and_forward_accelerometer_read_as_upstream(ours, figure):
    misses = [(pair, round(mine[figure], 3), reference[figure])
              for pair, mine, reference in zip(PAIRS, ours, UPSTREAM)
              if abs(mine[figure] - reference[figure]) > bench.tolerance(reference[figure])]
    assert misses == []


def test_the_gyro_aliases_the_servo_chatter_as_upstream(ours):
    for pair, mine, reference in zip(PAIRS, ours, UPSTREAM):
        if reference['gyro_std'] < 0.01:
            # A steady reading: at rest, saturated steering, or driving straight, where the
            # 2-substep chatter sampled every 10 substeps reads a constant +-0.476 rad/s
            # (its sign comes from round-off, on both sides).
            assert mine['gyro_std'] < 0.01, pair
            assert abs(mine['gyro_z']) == pytest.approx(abs(reference['gyro_z']), abs=0.01), pair
            assert abs(mine['accelerometer_y']) == pytest.approx(
                abs(reference['accelerometer_y']), rel=0.01, abs=0.01), pair
        else:
            # Turning below saturation the servo chatters irregularly, the gyro with it.
            assert reference['gyro_std'] > 0.3 and mine['gyro_std'] > 0.2, pair
    straight = dict(zip(PAIRS, ours))[(1.0, 0.0)]
    assert abs(straight['gyro_z']) == pytest.approx(0.476, abs=0.001)
    assert straight['yaw_rate'] == pytest.approx(0.0, abs=1e-3)


def test_the_kernel_is_upstreams_force_balance():
    config = PointRobotConfig()
    args = (config.mass, config.com_offset, config.yaw_inertia, config.gear,
            config.force_limit, config.servo_gain, config.damping, config.yaw_damping)
    # Terminal speed gear * force_limit / damping = 1.5 m/s: no acceleration left.
    dx, dy, turned, vx, vy, yaw_rate, ax, ay = upstream_step(0.0, 1.5, 0.0, 0.0, 1.0, 0.0,
                                                             *args, 0.02, 10)
    assert (vx, vy, yaw_rate, ax, ay) == pytest.approx((1.5, 0.0, 0.0, 0.0, 0.0), abs=1e-12)
    assert dx == pytest.approx(0.03) and dy == turned == 0.0
    # One 2 ms substep of saturated torque from rest. The free body turns about its centre
    # of mass, and the implicit damping (h * 0.005) adds a third to the inertia: what makes
    # the servo's 2-substep chatter +-0.476 rad/s.
    h = 0.002
    inertia = config.yaw_inertia + h * config.yaw_damping
    *_, yaw_rate, _, _ = upstream_step(0.0, 0.0, 0.0, 0.0, 0.0, 1.0, *args, h, 1)
    assert yaw_rate == pytest.approx(0.015 * h / inertia, rel=1e-3)
    chatter = 0.015 * h / (2.0 * inertia - 0.005 * h)
    assert chatter == pytest.approx(0.476, abs=0.001)


def closed_form_speed(throttle, t, tau=0.25, top=1.5):
    """Mean speed over (t - 0.1, t] of the first-order model driving straight from rest."""
    gain = 1.0 - math.exp(-0.02 / tau)
    speeds = [top * throttle * (1.0 - (1.0 - gain) ** k) for k in range(1, round(t / 0.02) + 1)]
    return sum(speeds[-5:]) / 5


def test_the_first_order_option_behaves_as_before():
    # Its figures as recorded before the upstream model existed, and its closed form.
    recorded = bench.read_traces(FIRST_ORDER)
    assert [(row['throttle'], row['steering']) for row in recorded] == PAIRS
    for (throttle, steering), reference in zip(PAIRS, recorded):
        mine = bench.figures(bench.drive_ours('first_order', throttle, steering))
        for name in bench.FIGURES:
            assert mine[name] == pytest.approx(reference[name], abs=1e-4), (throttle, name)
        if steering == 0.0:
            # Linear in the throttle (0.30 m/s at 0.2).
            for t in (0.5, 1.5):
                assert mine[f'speed_{t:g}'] == pytest.approx(closed_form_speed(throttle, t))
        # No dead zone and no chatter.
        assert mine['yaw_rate'] == pytest.approx(3.0 * steering, rel=0.01, abs=1e-9)
        assert mine['gyro_std'] < 1e-3
    assert closed_form_speed(0.2, 1.5) == pytest.approx(0.30, abs=0.01)


def test_the_ids_default_to_upstream_and_take_the_option():
    for env_id in reff_sim.ENV_IDS:
        assert gymnasium.spec(env_id).kwargs['robot_model'] == 'upstream'
    env = gymnasium.make('reff/Navigation1-v0')
    assert env.unwrapped.robot.model == 'upstream'
    env.close()
    env = gymnasium.make('reff/Fading0-v0', robot_model='first_order')
    assert env.unwrapped.robot.model == 'first_order'
    env.close()
    with pytest.raises(ValueError, match='robot_model'):
        PointTaskEnv('navigation', 0, robot_model='mujoco')
    world = PyBulletWorld()
    with pytest.raises(ValueError, match='robot model'):
        PointRobot(world, model='mujoco')
    world.close()
    assert ROBOT_MODELS == ('upstream', 'first_order')


def test_an_env_step_moves_the_robot_as_the_bare_model():
    # In the env (other bodies present, not touched) the pose follows the bare robot's.
    env = PointTaskEnv('navigation', 0)
    env.reset(seed=3)
    env.robot.reset(5.0, 5.0, 0.7)  # far outside the arena, nothing to touch
    rows = [[env.robot.x, env.robot.y, env.robot.yaw]]
    for _ in range(bench.STEPS):
        observation, *_ = env.step(np.array([1.0, 0.5], dtype=np.float32))
        rows.append([env.robot.x, env.robot.y, env.robot.yaw])
    env.close()
    bare = bench.drive_ours('upstream', 1.0, 0.5, yaw=0.7)
    np.testing.assert_allclose(np.array(rows)[:, :2] - [5.0, 5.0], bare[:, :2], atol=1e-6)
    np.testing.assert_allclose(np.unwrap(np.array(rows)[:, 2]), np.unwrap(bare[:, 2]),
                               atol=1e-6)
    assert observation[3] == pytest.approx(bare[-1, 3], abs=1e-5)


def test_a_contact_changes_the_upstream_models_state():
    world = PyBulletWorld()
    robot = PointRobot(world)
    wall = world.add_body('box', [0.05, 1.0, 0.2], 0.1, 0.0, 1 << 3, solid=True)
    world.set_pose(wall, 0.5, 0.0, 0.1, 0.0)
    robot.reset(0.0, 0.0, 0.0)
    for _ in range(100):
        robot.apply_action(1.0, 0.0)
        world.step()
        robot.sense()
    # Pinned against the wall: the velocimeter reads (almost) no speed, not 1.5 m/s.
    assert abs(robot.sensors()[3]) < 0.05
    assert robot.x == pytest.approx(0.35, abs=0.005)
    world.close()
