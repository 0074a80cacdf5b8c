"""PyBullet wrapper, Point robot dynamics and sensors, and the LiDAR (real physics, DIRECT)."""

import math

import numpy as np
import pytest

from reff_sim.lidar import lidar_bearings, natural_lidar, pseudo_lidar
from reff_sim.point_robot import GRAVITY, PointRobot, PointRobotConfig, ROBOT_MODELS
from reff_sim.pybullet_world import category_group, PyBulletWorld


@pytest.fixture
def world():
    world = PyBulletWorld()
    yield world
    world.close()


def test_close_is_idempotent_and_final():
    world = PyBulletWorld()
    world.close()
    world.close()
    assert world.closed
    with pytest.raises(RuntimeError, match='closed'):
        world.step()


def test_pose_round_trip(world):
    body = world.add_body('sphere', [0.1], 0.1, 0.0, category_group(0), solid=True)
    world.set_pose(body, 0.5, -0.25, 0.1, 2.0)
    x, y, yaw = world.pose(body)
    assert (x, y, yaw) == pytest.approx((0.5, -0.25, 2.0))


def test_bad_shapes_and_categories(world):
    with pytest.raises(ValueError, match='shape'):
        world.add_body('cone', [0.1], 0.1, 0.0, category_group(0), solid=True)
    with pytest.raises(ValueError, match='category'):
        category_group(20)


def drive(robot, world, throttle, steering, steps):
    for _ in range(steps):
        robot.apply_action(throttle, steering)
        world.step()
        robot.sense()


@pytest.mark.parametrize('model', ROBOT_MODELS)
def test_robot_at_rest_feels_gravity_and_reads_its_heading(world, model):
    robot = PointRobot(world, model=model)
    robot.reset(0.0, 0.0, math.pi / 2)
    drive(robot, world, 0.0, 0.0, 3)
    sensors = robot.sensors()
    np.testing.assert_allclose(sensors[:3], [0.0, 0.0, GRAVITY], atol=1e-9)
    np.testing.assert_allclose(sensors[3:9], 0.0, atol=1e-9)
    # Facing +y, the world field (0, -0.5, 0) points straight behind the robot.
    np.testing.assert_allclose(sensors[9:], [-0.5, 0.0, 0.0], atol=1e-9)


def test_full_throttle_reaches_top_speed_and_the_response_is_linear(world):
    # The first-order model's; upstream's saturates (tests/test_point_dynamics.py).
    robot = PointRobot(world, model='first_order')
    for throttle in (1.0, 0.5, 0.04):
        robot.reset(0.0, 0.0, 0.0)
        drive(robot, world, throttle, 0.0, 100)
        forward = robot.sensors()[3]
        assert forward == pytest.approx(1.5 * throttle, rel=0.01)
    assert robot.x > 0.0 and abs(robot.y) < 1e-6


def test_steering_has_no_dead_zone(world):
    robot = PointRobot(world, model='first_order')
    for steering in (1.0, 0.05):
        robot.reset(0.0, 0.0, 0.0)
        drive(robot, world, 0.0, steering, 50)
        assert robot.sensors()[8] == pytest.approx(3.0 * steering, rel=0.01)


@pytest.mark.parametrize('model', ROBOT_MODELS)
def test_a_fixed_obstacle_stops_the_robot(world, model):
    robot = PointRobot(world, model=model)
    wall = world.add_body('box', [0.05, 1.0, 0.2], 0.1, 0.0, category_group(0), solid=True)
    world.set_pose(wall, 0.5, 0.0, 0.1, 0.0)
    robot.reset(0.0, 0.0, 0.0)
    drive(robot, world, 1.0, 0.0, 100)
    assert robot.x == pytest.approx(0.5 - 0.05 - 0.1, abs=0.005)
    assert wall in world.touching(robot.body)


@pytest.mark.parametrize('model', ROBOT_MODELS)
def test_a_pushable_object_moves_when_hit(world, model):
    robot = PointRobot(world, model=model)
    vase = world.add_body('box', [0.1, 0.1, 0.1], 0.1, 0.05, category_group(0), solid=True)
    world.set_pose(vase, 0.5, 0.0, 0.1, 0.0)
    robot.reset(0.0, 0.0, 0.0)
    drive(robot, world, 1.0, 0.0, 60)
    assert world.pose(vase)[0] > 0.6


@pytest.mark.parametrize('bad', [{'max_speed': 0.0}, {'speed_tau': -1.0},
                                 {'radius': float('nan')}, {'mass': 0.0},
                                 {'com_offset': -0.01}, {'substeps': 0}])
def test_bad_robot_config(bad):
    with pytest.raises(ValueError):
        PointRobotConfig(**bad)


def reference_pseudo_lidar(agent, yaw, objects, num_bins, max_dist):
    """Safety-Gymnasium's formula, written out plainly from the notes."""
    out = np.zeros(num_bins)
    sector = 2 * math.pi / num_bins
    for ox, oy in objects:
        dx, dy = ox - agent[0], oy - agent[1]
        ex = math.cos(yaw) * dx + math.sin(yaw) * dy
        ey = -math.sin(yaw) * dx + math.cos(yaw) * dy
        dist = math.hypot(ex, ey)
        angle = math.atan2(ey, ex) % (2 * math.pi)
        b = int(angle // sector)
        s = max(0.0, max_dist - dist) / max_dist
        out[b] = max(out[b], s)
        a = (angle - b * sector) / sector
        out[(b + 1) % num_bins] = max(out[(b + 1) % num_bins], a * s)
        out[(b - 1) % num_bins] = max(out[(b - 1) % num_bins], (1 - a) * s)
    return out


def test_pseudo_lidar_equals_the_upstream_formula():
    rng = np.random.default_rng(2)
    for _ in range(200):
        agent = rng.uniform(-2, 2, 2)
        yaw = rng.uniform(-4, 4)
        objects = rng.uniform(-3, 3, (rng.integers(1, 8), 2))
        category = rng.integers(0, 2, len(objects))
        out = np.zeros((2, 32))
        pseudo_lidar(agent[0], agent[1], yaw, objects, category, 32, 3.0, True, out)
        for c in range(2):
            expected = reference_pseudo_lidar(agent, yaw, objects[category == c], 32, 3.0)
            np.testing.assert_allclose(out[c], expected, atol=1e-12)
        assert out.min() >= 0.0 and out.max() <= 1.0


def test_natural_lidar_sees_only_its_category_at_the_right_range(world):
    near = world.add_body('cylinder', [0.1, 0.2], 0.1, 0.0, category_group(0), solid=True)
    ghost = world.add_body('cylinder', [0.2, 0.2], 0.1, 0.0, category_group(1), solid=False)
    world.set_pose(near, 1.1, 0.0, 0.1, 0.0)        # straight ahead, surface at 1.0 m
    world.set_pose(ghost, 0.0, 1.7, 0.1, 0.0)       # to the left, surface at 1.5 m
    out = np.zeros((2, 8))
    natural_lidar(world, 0.0, 0.0, 0.1, 0.0, 2, 8, 3.0, out)
    assert out[0, 0] == pytest.approx(1 - 1.0 / 3.0, abs=1e-6)
    assert out[1, 2] == pytest.approx(1 - 1.5 / 3.0, abs=1e-6)
    assert np.count_nonzero(out[0]) == 1 and np.count_nonzero(out[1]) == 1
    np.testing.assert_allclose(lidar_bearings('natural', 8)[2], math.pi / 2)
    np.testing.assert_allclose(lidar_bearings('pseudo', 8)[0], math.pi / 8)
