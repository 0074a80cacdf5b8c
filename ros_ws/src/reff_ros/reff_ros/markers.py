"""RViz / Foxglove markers from plain arrays: the simulated world and a reward graph."""

from collections.abc import Iterable

from geometry_msgs.msg import Point
import numpy as np
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker, MarkerArray

WORLD_COLOURS = {
    'goal': (0.16, 0.67, 0.27), 'buttons': (0.9, 0.59, 0.12), 'machines': (0.9, 0.59, 0.12),
    'hazards': (0.27, 0.43, 0.86), 'risk_areas': (0.27, 0.43, 0.86),
    'gremlins': (0.59, 0.24, 0.67), 'robots': (0.59, 0.24, 0.67),
    'vases': (0.16, 0.67, 0.67), 'extent': (0.6, 0.6, 0.6)}

PALETTE = [(0.9, 0.6, 0.1), (0.2, 0.7, 0.3), (0.3, 0.45, 0.9), (0.6, 0.25, 0.7),
           (0.2, 0.7, 0.7), (0.5, 0.5, 0.5)]
"""Graph node colours by LiDAR category; the agent and goal nodes (category < 0) are red."""


def world_markers(extent: float, objects: Iterable[tuple[str, np.ndarray, float]],
                  goal: np.ndarray, goal_radius: float, stamp: object,
                  frame_id: str) -> MarkerArray:
    """Return a square arena of half-size ``extent``, objects and goal as markers.

    ``objects`` holds (category, (n, 2) positions, footprint radius) per kind of
    object; each category is a namespace, each object a cylinder of its footprint.
    """
    markers = MarkerArray()

    def marker(namespace: str, kind: int, x: float, y: float, diameter: float) -> Marker:
        item = Marker(ns=namespace, id=len(markers.markers), type=kind, action=Marker.ADD)
        item.header.stamp = stamp
        item.header.frame_id = frame_id
        item.pose.position.x, item.pose.position.y = float(x), float(y)
        item.pose.orientation.w = 1.0
        item.scale.x = item.scale.y = float(diameter)
        item.scale.z = 0.05
        r, g, b = WORLD_COLOURS.get(namespace, (0.3, 0.3, 0.3))
        item.color = ColorRGBA(r=r, g=g, b=b, a=0.8)
        markers.markers.append(item)
        return item

    outline = marker('extent', Marker.LINE_STRIP, 0.0, 0.0, 0.02)
    corners = [(-1, -1), (1, -1), (1, 1), (-1, 1), (-1, -1)]
    outline.points = [Point(x=extent * cx, y=extent * cy, z=0.0) for cx, cy in corners]
    for category, positions, footprint in objects:
        for x, y in positions:
            marker(category, Marker.CYLINDER, x, y, 2.0 * footprint)
    marker('goal', Marker.CYLINDER, goal[0], goal[1], 2.0 * goal_radius)
    return markers


def graph_markers(positions: np.ndarray, categories: np.ndarray,
                  edges: Iterable[tuple[int, int, float]], header: object) -> MarkerArray:
    """Return a graph as node spheres and weighted edge lines.

    ``positions`` (n, 2) in the header's frame, ``categories`` (n,) (< 0: agent or goal),
    ``edges`` (i, j, weight in [0, 1]); heavier edges are drawn more opaque.
    """
    nodes = Marker(header=header, ns='reff_nodes', id=0, type=Marker.SPHERE_LIST,
                   action=Marker.ADD)
    nodes.scale.x = nodes.scale.y = nodes.scale.z = 0.12
    nodes.pose.orientation.w = 1.0
    for (x, y), category in zip(np.asarray(positions).tolist(),
                                np.asarray(categories).tolist()):
        nodes.points.append(Point(x=x, y=y, z=0.0))
        r, g, b = (0.85, 0.15, 0.15) if category < 0 else PALETTE[category % len(PALETTE)]
        nodes.colors.append(ColorRGBA(r=r, g=g, b=b, a=1.0))
    line = Marker(header=header, ns='reff_edges', id=1, type=Marker.LINE_LIST,
                  action=Marker.ADD)
    line.scale.x = 0.01
    line.pose.orientation.w = 1.0
    for i, j, weight in edges:
        for k in (i, j):
            x, y = positions[k]
            line.points.append(Point(x=float(x), y=float(y), z=0.0))
            line.colors.append(ColorRGBA(r=0.2, g=0.2, b=0.2, a=float(0.2 + 0.8 * weight)))
    return MarkerArray(markers=[nodes, line])
