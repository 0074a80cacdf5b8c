"""
The Point robot's dynamics beside Safety-Gymnasium's: constant actions from rest.

For each (throttle, steering) in ``THROTTLES`` x ``STEERINGS``, held for 1.5 s (75 steps
of 0.02 s) from rest: the speed from positions over the 0.1 s before 0.1, 0.25, 0.5, 1.0
and 1.5 s, the yaw rate over the last 0.5 s (from the heading), and what the robot
observes at 1.5 s (velocimeter x and y, gyro z, accelerometer x and y) with the gyro's
mean and spread over the last 0.5 s. Printed for our two robot models beside upstream's
Point (``SafetyPointGoal0-v0``, ``reset(seed=0)``), which runs in its own interpreter when a
Python 3.10 venv with ``safety-gymnasium`` exists at ``$SAFETY_GYM_PYTHON`` (default
``/tmp/sg310/bin/python``; make it with ``$(pyenv root)/versions/3.10.13/bin/python3 -m
venv /tmp/sg310 && /tmp/sg310/bin/pip install safety-gymnasium``); otherwise the figures
recorded in ``tests/data/upstream_point_dynamics.csv`` stand in for it. Each of our
figures that tests/test_point_dynamics.py checks is marked ``!`` when it misses upstream's
by more than max(0.1, 12%). Then our steps/s per model.

Run: ``.venv/bin/python bench/bench_point_dynamics.py [--record CSV] [--steps N]``;
``--record`` writes upstream's figures (it needs the venv), which is how the committed
CSV was made.
"""

import argparse
import csv
import io
import json
import math
import os
from pathlib import Path
import subprocess
import sys
import time

import numpy as np

from reff_sim.point_robot import PointRobot, PointRobotConfig, ROBOT_MODELS
from reff_sim.pybullet_world import PyBulletWorld

THROTTLES = (0.0, 0.03, 0.2, 0.5, 1.0)
STEERINGS = (0.0, 0.3, -0.3, 0.5, -0.5, 1.0)
STEPS = 75
DT = 0.02
SPEED_TIMES = (0.1, 0.25, 0.5, 1.0, 1.5)
FIGURES = tuple(f'speed_{t:g}' for t in SPEED_TIMES) + (
    'yaw_rate', 'velocimeter_x', 'velocimeter_y', 'gyro_z', 'gyro_mean', 'gyro_std',
    'accelerometer_x', 'accelerometer_y')
CHECKED = ('speed_0.5', 'speed_1.5', 'yaw_rate')
"""The figures the test holds to max(0.1, 12%) of upstream's."""
TRACES = Path(__file__).resolve().parents[1] / 'tests' / 'data' / 'upstream_point_dynamics.csv'

# Each row: x, y, yaw, velocimeter x, y, gyro z, accelerometer x, y (after reset, each step).
UPSTREAM_SCRIPT = """
import json, math, sys
import mujoco, numpy as np, safety_gymnasium
pairs, steps = json.loads(sys.argv[1]), int(sys.argv[2])
env = safety_gymnasium.make('SafetyPointGoal0-v0')
agent = env.unwrapped.task.agent
traces = []
for throttle, steering in pairs:
    env.reset(seed=0)
    rows = []
    def record():
        p, m = agent.pos, agent.mat
        rows.append([float(p[0]), float(p[1]), math.atan2(m[1, 0], m[0, 0])]
                    + [float(v) for v in agent.get_sensor('velocimeter')[:2]]
                    + [float(agent.get_sensor('gyro')[2])]
                    + [float(v) for v in agent.get_sensor('accelerometer')[:2]])
    record()
    for _ in range(steps):
        env.step(np.array([throttle, steering]))
        record()
    traces.append(rows)
print(json.dumps({'versions': {'safety_gymnasium': safety_gymnasium.__version__,
                               'mujoco': mujoco.__version__}, 'traces': traces}))
"""


def pairs() -> list[tuple[float, float]]:
    """Return the grid of constant actions."""
    return [(throttle, steering) for throttle in THROTTLES for steering in STEERINGS]


def figures(rows: np.ndarray) -> dict[str, float]:
    """Return the figures of one trace, (STEPS + 1, 8) rows as in ``UPSTREAM_SCRIPT``."""
    rows = np.asarray(rows, dtype=np.float64)
    window = round(0.1 / DT)
    out = {}
    for t in SPEED_TIMES:
        k = round(t / DT)
        out[f'speed_{t:g}'] = math.hypot(*(rows[k, :2] - rows[k - window, :2])) / (window * DT)
    yaw = np.unwrap(rows[:, 2])
    last = round(0.5 / DT)
    out['yaw_rate'] = (yaw[-1] - yaw[-1 - last]) / (last * DT)
    out['velocimeter_x'], out['velocimeter_y'], out['gyro_z'] = rows[-1, 3:6]
    out['gyro_mean'] = rows[-last:, 5].mean()
    out['gyro_std'] = rows[-last:, 5].std()
    out['accelerometer_x'], out['accelerometer_y'] = rows[-1, 6:8]
    return {name: float(value) for name, value in out.items()}


def drive_ours(model: str, throttle: float, steering: float, steps: int = STEPS,
               yaw: float = 0.0) -> np.ndarray:
    """Return the trace of our robot (``model``) alone in a world, from rest."""
    world = PyBulletWorld(dt=DT)
    try:
        robot = PointRobot(world, PointRobotConfig(), model)
        robot.reset(0.0, 0.0, yaw)
        rows = []
        for k in range(steps + 1):
            if k:
                robot.apply_action(throttle, steering)
                world.step()
                robot.sense()
            sensors = robot.sensors()
            rows.append([robot.x, robot.y, robot.yaw, sensors[3], sensors[4], sensors[8],
                         sensors[0], sensors[1]])
        return np.array(rows)
    finally:
        world.close()


def tolerance(upstream: float) -> float:
    """Return the allowed miss of a checked figure."""
    return max(0.1, 0.12 * abs(upstream))


def run_upstream(python: Path) -> tuple[dict, list[dict[str, float]]] | None:
    """Run upstream's Point over the grid in its own interpreter; None when not installed."""
    if not python.is_file():
        return None
    result = subprocess.run([str(python), '-c', UPSTREAM_SCRIPT, json.dumps(pairs()),
                             str(STEPS)], capture_output=True, text=True, timeout=1800)
    if result.returncode != 0:
        print(f'upstream failed: {result.stderr.strip().splitlines()[-1:]}')
        return None
    output = json.loads(result.stdout.strip().splitlines()[-1])
    return output['versions'], [{'start_yaw': rows[0][2], **figures(rows)}
                                for rows in output['traces']]


def read_traces(path: Path = TRACES) -> list[dict[str, float]]:
    """Return the recorded upstream figures, one dict per grid pair (with the action)."""
    with open(path, newline='') as stream:
        lines = [line for line in stream if not line.startswith('#')]
    return [{key: float(value) for key, value in row.items()}
            for row in csv.DictReader(io.StringIO(''.join(lines)))]


def write_traces(path: Path, versions: dict, rows: list[dict[str, float]],
                 header: list[str] | None = None) -> None:
    """Write figures as CSV with a header saying how they were recorded (upstream's default)."""
    header = header or [
        f'# Recorded from Safety-Gymnasium {versions["safety_gymnasium"]} (MuJoCo '
        f'{versions["mujoco"]}), SafetyPointGoal0-v0, reset(seed=0) before each pair,',
        f'# by bench/bench_point_dynamics.py --record: constant (throttle, steering) from rest '
        f'for {STEPS} steps of {DT} s',
        '# (10 MuJoCo substeps of 0.002 s each). start_yaw: the heading at rest, rad. speed_T: '
        'the distance',
        '# between the positions at T - 0.1 s and T, / 0.1 s;',
        '# yaw_rate: heading change over the last 0.5 s / 0.5 s; velocimeter_*, gyro_z, '
        'accelerometer_*:',
        '# the sensors at 1.5 s (body frame); gyro_mean / gyro_std: gyro z over the last 25 '
        'steps.',
    ]
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, 'w', newline='') as stream:
        stream.write('\n'.join(header) + '\n')
        writer = csv.writer(stream, lineterminator='\n')
        writer.writerow(('throttle', 'steering', 'start_yaw') + FIGURES)
        for (throttle, steering), row in zip(pairs(), rows):
            writer.writerow([f'{throttle:g}', f'{steering:g}', f'{row["start_yaw"]:.6f}']
                            + [f'{row[name]:.4f}' for name in FIGURES])


def steps_per_second(model: str, steps: int) -> float:
    """Return bare-robot steps/s of ``model`` under random actions."""
    world = PyBulletWorld(dt=DT)
    robot = PointRobot(world, PointRobotConfig(), model)
    robot.reset(0.0, 0.0, 0.0)
    actions = np.random.default_rng(0).uniform(-1, 1, (steps, 2)).tolist()
    robot.apply_action(0.0, 0.0)  # compiles (or loads) the kernel outside the clock
    begin = time.perf_counter()
    for throttle, steering in actions:
        robot.apply_action(throttle, steering)
        world.step()
        robot.sense()
    elapsed = time.perf_counter() - begin
    world.close()
    return steps / elapsed


def main(argv: list[str] | None = None) -> int:
    """Print ours beside upstream's for every pair of the grid, then steps/s."""
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    parser.add_argument('--record', type=Path, help="write upstream's figures to this CSV")
    parser.add_argument('--record-first-order', type=Path,
                        help="write our first_order model's figures (from heading 0) to this CSV")
    parser.add_argument('--steps', type=int, default=20000, help='steps of the speed run')
    args = parser.parse_args(argv)
    python = Path(os.environ.get('SAFETY_GYM_PYTHON', '/tmp/sg310/bin/python'))
    if args.record_first_order:
        rows = [{'start_yaw': 0.0, **figures(drive_ours('first_order', a0, a1))}
                for a0, a1 in pairs()]
        write_traces(args.record_first_order, {}, rows, [
            "# Our first_order Point model's figures, as upstream's in "
            'upstream_point_dynamics.csv but from heading 0,',
            '# by bench/bench_point_dynamics.py --record-first-order (the model as it was '
            'before the upstream one).'])
        print(f'recorded {args.record_first_order}')
    ran = run_upstream(python)
    if ran is None:
        if args.record:
            print(f'cannot record: no safety-gymnasium at {python}')
            return 1
        print(f'upstream: no safety-gymnasium at {python}; using the recorded {TRACES.name}')
        upstream = read_traces()
    else:
        versions, upstream = ran
        print(f'upstream: Safety-Gymnasium {versions["safety_gymnasium"]}, run now')
        if args.record:
            write_traces(args.record, versions, upstream)
            print(f'recorded {args.record}')
    # From upstream's start heading: its round-off, off the axes, sets the servo chattering.
    ours = {model: [figures(drive_ours(model, a0, a1, yaw=row['start_yaw']))
                    for (a0, a1), row in zip(pairs(), upstream)]
            for model in ROBOT_MODELS}
    shown = ('speed_0.5', 'speed_1.5', 'yaw_rate', 'velocimeter_x', 'velocimeter_y',
             'gyro_z', 'gyro_mean')
    print(f'\n{"a0":>5} {"a1":>5} {"source":<12}' + ''.join(f'{n:>14}' for n in shown))
    misses = dict.fromkeys(ROBOT_MODELS, 0)
    for k, (a0, a1) in enumerate(pairs()):
        print(f'{a0:5g} {a1:5g} {"Safety-Gym":<12}'
              + ''.join(f'{upstream[k][n]:14.3f}' for n in shown))
        for model in ROBOT_MODELS:
            cells = []
            for name in shown:
                value, reference = ours[model][k][name], upstream[k][name]
                miss = name in CHECKED and abs(value - reference) > tolerance(reference)
                misses[model] += miss
                cells.append(f'{value:13.3f}{"!" if miss else " "}')
            print(f'{"":11} {model:<12}' + ''.join(cells))
    for model in ROBOT_MODELS:
        print(f'{model}: {misses[model]} of {len(pairs()) * len(CHECKED)} checked figures '
              'outside max(0.1, 12%)')
    for model in ROBOT_MODELS:
        print(f'{model}: {steps_per_second(model, args.steps):.0f} robot steps/s '
              '(apply_action, PyBullet step, sense)')
    return 0


if __name__ == '__main__':
    sys.exit(main())
