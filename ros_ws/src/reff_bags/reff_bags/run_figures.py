"""
Figures of a recorded stack run: the world with the robot's path and LiDAR graph, and traces.

``world_figure`` draws one episode top-down (like the paper's Figures 11 and 12):
the arena and objects from the ``reff/world`` markers sim_node publishes at each
episode start, the robot's path from the ``reff/step`` records, and the graph of
Algorithm 1 at a few moments, rebuilt from the recorded scans and placed in the
world by the robot's pose at that stamp. ``trace_figure`` plots R_eff, the
cumulative r_int and kappa over each episode's steps.
"""

import math
from pathlib import Path

import numpy as np

from reff_bags.bag_reader import BagReader, MessageDecoder
from reff_bags.bag_traces import StepTrace
from reff_reward.scan_set_reward import ScanSetReward, ScanSetSettings
from reff_ros.conversions import time_to_ns

WORLD_TOPIC = 'reff/world'
CATEGORY_COLOURS = {
    'goal': 'tab:green', 'buttons': 'tab:orange', 'machines': 'tab:orange',
    'hazards': 'tab:blue', 'risk_areas': 'tab:blue', 'gremlins': 'tab:purple',
    'robots': 'tab:purple', 'vases': 'tab:cyan', 'obstacles': 'tab:gray'}


def read_worlds(reader: BagReader) -> dict[int, list[dict]]:
    """Return the world markers by stamp (ns): dicts of namespace, type, x, y, size, points."""
    topic = next((t for t in reader.topics if t.endswith(WORLD_TOPIC)), None)
    if topic is None:
        return {}
    decoder = MessageDecoder(reader)
    worlds = {}
    for message in reader.messages({topic}):
        decoded = decoder.decode(message)
        items = []
        for marker in decoded.markers:
            stamp = time_to_ns(marker.header.stamp)
            items.append({'ns': marker.ns, 'type': marker.type,
                          'x': marker.pose.position.x, 'y': marker.pose.position.y,
                          'size': marker.scale.x,
                          'points': [(p.x, p.y) for p in marker.points]})
        if items:
            worlds[stamp] = items
    return worlds


def graphs_at(scans: dict[int, dict], stamps: list[int], settings: ScanSetSettings,
              rows: dict[int, StepTrace]) -> dict[int, object]:
    """Return the LidarGraph at each of ``stamps``, replaying each episode's scans up to it.

    ``rows`` and ``scans`` are what :meth:`RunLoader.load` returns with ``with_scans``.
    """
    reward = ScanSetReward(settings)
    wanted = set(stamps)
    graphs = {}
    for stamp in sorted(scans):
        readings = scans[stamp]
        row = rows.get(stamp)
        if len(readings) < len(settings.categories) or row is None or row.step is None:
            continue
        try:
            result = reward.evaluate([readings[c] for c in range(len(settings.categories))],
                                     row.episode_start, keep_graphs=stamp in wanted)
        except ValueError:
            continue
        if stamp in wanted:
            graphs[stamp] = result.metrics.graphs.graph(0)
    return graphs


def world_figure(path: Path, episode: list[StepTrace], world: list[dict] | None,
                 graphs: dict[int, object], categories: tuple[str, ...], title: str) -> Path:
    """Draw one episode top-down, one panel per graph moment; return the path."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    from matplotlib.patches import Circle

    moments = sorted(graphs.items()) or [(episode[-1].stamp_ns, None)]
    figure, panels = plt.subplots(1, len(moments), figsize=(4.6 * len(moments), 4.9),
                                  squeeze=False)
    xs = np.array([r.x for r in episode])
    ys = np.array([r.y for r in episode])
    extent = max(2.0, float(np.nanmax(np.abs(np.concatenate([xs, ys])))) + 0.5)
    for item in world or []:
        for x, y in item['points']:
            extent = max(extent, abs(x) + 0.5, abs(y) + 0.5)
    for axes, (stamp, graph) in zip(panels[0], moments):
        for item in world or []:
            colour = CATEGORY_COLOURS.get(item['ns'], 'tab:gray')
            if item['points']:
                px, py = zip(*item['points'])
                axes.plot(px, py, color='0.6', lw=1.0)
            else:
                axes.add_patch(Circle((item['x'], item['y']), max(item['size'] / 2, 0.06),
                                      color=colour, alpha=0.7 if item['ns'] == 'goal' else 0.3,
                                      lw=0))
        index = next(k for k, r in enumerate(episode) if r.stamp_ns == stamp)
        row = episode[index]
        axes.plot(xs, ys, color='tab:red', lw=0.8, alpha=0.25)
        axes.plot(xs[:index + 1], ys[:index + 1], color='tab:red', lw=1.4)
        if graph is not None:
            cos, sin = math.cos(row.yaw), math.sin(row.yaw)
            world_xy = np.column_stack([
                row.x + cos * graph.position[:, 0] - sin * graph.position[:, 1],
                row.y + sin * graph.position[:, 0] + cos * graph.position[:, 1]])
            for i, j, weight in graph.edges():
                axes.plot(world_xy[[i, j], 0], world_xy[[i, j], 1], color='k',
                          alpha=0.08 + 0.5 * weight ** 2, lw=0.7)
            for k, category in enumerate(graph.categories.tolist()):
                name = 'agent' if category < 0 else categories[category]
                axes.plot(*world_xy[k], 'o', ms=7 if category < 0 else 5, mec='k', mew=0.5,
                          color='tab:red' if category < 0 else CATEGORY_COLOURS.get(name, 'k'))
        value = f'R_eff {row.r_eff:.3f}' if math.isfinite(row.r_eff) else 'goal not seen'
        kappa = f', kappa {row.kappa:.3f}' if math.isfinite(row.kappa) else ''
        axes.set(xlim=(-extent, extent), ylim=(-extent, extent), aspect='equal',
                 xlabel='x [m]', title=f'step {row.step}: {value}{kappa}')
    panels[0][0].set_ylabel('y [m]')
    figure.suptitle(title + ' (robot red; graph nodes coloured by category; '
                    'darker edges conduct more)', fontsize=10)
    figure.tight_layout()
    figure.savefig(path, dpi=100)
    plt.close(figure)
    return path


def trace_figure(path: Path, episodes: list[list[StepTrace]]) -> Path:
    """Plot R_eff, cumulative r_int and kappa over each episode's steps; return the path."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    figure, axes = plt.subplots(3, 1, figsize=(7, 6.5), sharex=True)
    for episode in episodes:
        steps = np.arange(len(episode))
        resistance = np.array([r.r_eff for r in episode])
        intrinsic = np.nan_to_num(np.array([r.r_int for r in episode]), nan=0.0)
        kappa = np.array([r.kappa for r in episode])
        label = f'episode {episode[-1].episode}'
        axes[0].plot(steps, np.where(np.isfinite(resistance), resistance, np.nan), lw=0.9,
                     label=label)
        axes[1].plot(steps, np.cumsum(intrinsic), lw=0.9)
        axes[2].plot(steps, kappa, lw=0.9)
    axes[0].set_ylabel('R_eff (agent, goal)')
    axes[1].set_ylabel('cumulative r_int')
    axes[2].set_ylabel('kappa (lambda_2)')
    axes[2].set_xlabel('timestep')
    if episodes:
        axes[0].legend(fontsize=7, loc='upper right')
    figure.suptitle('Reward traces of the recorded run')
    figure.tight_layout()
    figure.savefig(path, dpi=110)
    plt.close(figure)
    return path
