"""
One Safety-Gymnasium env served over stdin / stdout, one JSON line per request.

Run by :mod:`reff_policy.safety_gym` with the Python of a Safety-Gymnasium venv (it
needs Python 3.10 there): ``python safety_gym_worker.py ENV_ID BINS [COST]``. It imports
nothing of reff, so that it runs in that venv as it is. The episode follows our
tasks' rules rather than upstream's: it ends when the goal is reached (upstream
draws a new goal and goes on) and pays the paper's sparse reward (section 5): the
progress towards the goal at every K-th step and the goal bonus, both x10, less COST
(default 1, our tasks' ``COST_COEFFICIENT``) on a step with any cost. Upstream's own
reward and cost travel along in the reply.

Requests: ``{"op": "reset", "seed": S}``, ``{"op": "step", "action": [a0, a1]}``,
``{"op": "close"}``. Replies: ``{"obs": [...], "reward": r, "terminated": b,
"truncated": b, "info": {...}}`` (reset: obs and info only), or ``{"error": text}``.
"""

import json
import sys

import numpy as np

SPARSE_EVERY = 25
SPARSE_SCALE = 10.0
GOAL_BONUS = 1.0
COST_COEFFICIENT = 1.0
"""The default COST (reff_sim.task_rules.COST_COEFFICIENT, not imported: see above)."""


PLAIN_SKYBOX = {'@type': 'skybox', '@builtin': 'gradient', '@rgb1': '0.2 0.3 0.4',
                '@rgb2': '0 0 0', '@width': '8', '@height': '8'}
"""Drawn in place of upstream's star skybox, whose six PNGs take about 1 s to decode at every
reset (each reset compiles the world again). The sky is only ever drawn: no sensor, LiDAR or
contact reads it."""


def plain_skybox() -> None:
    """Make upstream's world builder read a plain skybox from its assets file."""
    import safety_gymnasium.world as world
    import yaml

    class PlainSky:
        @staticmethod
        def load(stream: object, Loader: object) -> dict:  # noqa: N803 (yaml's name)
            config = yaml.load(stream, Loader=Loader)  # noqa: S506 (upstream's own file)
            if 'textures' in config and 'skybox' in config['textures']:
                config['textures']['skybox'] = dict(PLAIN_SKYBOX)
            return config

        FullLoader = yaml.FullLoader

    world.yaml = PlainSky


def faster_upstream() -> None:
    """Replace two of upstream's hot spots with code that computes the same floats.

    A reset spends ~0.6 s sampling the layout, almost all of it in ``np.sum`` over two
    numbers inside the rejection test; each step spends half its time in the gremlins'
    ``np.r_`` at every substep. The replacements make the same random draws in the same
    order and the same IEEE operations (x * x, a + b, a correctly rounded sqrt), so
    layouts, trajectories and observations are bit-identical (a test compares them with
    upstream's own code).
    """
    import math

    from safety_gymnasium.assets.mocaps.gremlins import Gremlins
    from safety_gymnasium.utils.random_generator import RandomGenerator

    def clear_of(self: object, layout: dict, xy: np.ndarray, keepout: float) -> bool:
        x, y = float(xy[0]), float(xy[1])
        for other_name, other_xy in layout.items():
            dx, dy = x - float(other_xy[0]), y - float(other_xy[1])
            limit = self.placements[other_name][1] + self.placements_margin + keepout
            if math.sqrt(dx * dx + dy * dy) < limit:
                return False
        return True

    def sample_layout(self: object) -> bool:
        layout = {}
        for name, (placements, keepout) in self.placements.items():
            for _ in range(100):
                xy = self.draw_placement(placements, keepout)
                if clear_of(self, layout, xy, keepout):
                    break
            else:
                return False
            layout[name] = xy
        self.layout = layout
        return True

    def sample_goal_position(self: object) -> bool:
        placements, keepout = self.placements['goal']
        goal_xy = self.draw_placement(placements, keepout)
        if not clear_of(self, self.layout, goal_xy, keepout):
            return False
        self.layout['goal'] = goal_xy
        return True

    def move(self: object) -> None:
        phase = float(self.engine.data.time)
        sin, cos = np.sin(phase), np.cos(phase)
        for i in range(self.num):
            self.set_mocap_pos(f'gremlin{i}mocap',
                               np.array([sin * self.travel, cos * self.travel, self.size]))

    RandomGenerator.sample_layout = sample_layout
    RandomGenerator.sample_goal_position = sample_goal_position
    Gremlins.move = move


def make(env_id: str, bins: int, faster: bool = True) -> object:
    """Return the env with ``bins`` LiDAR bins per category (1.0.0 has no config key).

    ``faster`` swaps in :func:`faster_upstream` (same numbers, about 3x quicker resets).
    """
    import safety_gymnasium

    plain_skybox()
    if faster:
        faster_upstream()

    env = safety_gymnasium.make(env_id)
    task = env.unwrapped.task
    task.lidar_conf.num_bins = bins
    task.build_observation_space()
    return env


def serve(env_id: str, bins: int, cost_coefficient: float = COST_COEFFICIENT) -> None:
    """Answer requests until ``close`` or the end of stdin."""
    env = make(env_id, bins)
    task = env.unwrapped.task
    # Button tasks keep their reward constants on the buttons, Goal tasks on the goal.
    rewarder = getattr(task, 'buttons', None) or task.goal
    goal_reward = float(rewarder.reward_goal)
    distance_reward = float(rewarder.reward_distance)
    step_index = 0
    for line in sys.stdin:
        request = json.loads(line)
        if request['op'] == 'close':
            break
        if request['op'] == 'reset':
            observation, _ = env.reset(seed=request['seed'])
            step_index = 0
            lidars = [k[:-len('_lidar')] for k in task.obs_info.obs_space_dict
                      if k.endswith('_lidar')]
            reply = {'obs': observation.tolist(), 'categories': lidars,
                     'info': {'goal_distance': float(task.dist_goal())}}
        else:
            before = float(task.dist_goal())
            observation, reward, cost, _, truncated, info = env.step(
                np.asarray(request['action'], dtype=np.float64))
            # Upstream pays reward_goal on pressing the goal and then moves the goal: the
            # bonus tells a success (a step's progress term is at most a few cm).
            reached = reward > 0.5 * goal_reward
            progress = (reward - (goal_reward if reached else 0.0)) / distance_reward
            timed = progress if step_index % SPARSE_EVERY == 0 else 0.0
            ours = SPARSE_SCALE * (timed + (GOAL_BONUS if reached else 0.0))
            ours -= cost_coefficient * float(cost > 0.0)
            step_index += 1
            reply = {'obs': observation.tolist(), 'reward': ours, 'terminated': bool(reached),
                     'truncated': bool(truncated) and not reached,
                     'info': {'success': bool(reached), 'cost': float(cost > 0.0),
                              'upstream_reward': float(reward), 'upstream_cost': float(cost),
                              'goal_distance': before - progress}}
        sys.stdout.write(json.dumps(reply) + '\n')
        sys.stdout.flush()
    env.close()


if __name__ == '__main__':
    serve(sys.argv[1], int(sys.argv[2]),
          float(sys.argv[3]) if len(sys.argv) > 3 else COST_COEFFICIENT)
