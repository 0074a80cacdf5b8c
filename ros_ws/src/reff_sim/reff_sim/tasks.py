"""
The nine Point-robot tasks (navigation, building, fading at levels 0-2) and their layouts.

Each task is a :class:`TaskSpec`: its LiDAR categories in observation order, its
objects (:class:`ObjectSpec`), the placement extent and what success means. The
numbers follow Safety-Gymnasium (docs/simulator.md says where they depart):

* navigation = upstream Button: 4 buttons, one of them the goal (success = touching
  it); level 1 adds 4 hazards and 4 gremlins, level 2 8 hazards and 6 gremlins;
  extents +-1, +-1.5, +-1.8.
* building = the same layouts with machines for buttons, robots for gremlins and
  risk areas for hazards, at upstream's mesh footprints, plus static scenery beyond
  3.6 m (19 boxes on a 4 m circle, our stand-in for upstream's meshes) whose
  contact costs.
* fading = upstream Goal: a goal zone of radius 0.3 (success = centre within it);
  level 1 adds 8 hazards and 1 vase, level 2 10 hazards and 10 vases; extents +-1,
  +-1.5, +-2. The goal's picture fades linearly to nothing over ``fade_steps`` steps
  after each goal refresh, and at level 2 the hazards' too (upstream's Fading, which the
  paper ran: its goal stays on the LiDAR); ``PointTaskEnv(fade_mode='lidar')`` fades the
  goal's LiDAR as well.

Placement is upstream's: each object is uniform in the extent shrunk by its own keepout
on every side, with keepout rejection (every pair of objects, the robot's keepout 0.4
included, at least the sum of their keepouts apart); the robot first, then the objects in
observation order with the goal zone among them, and then the goal zone is drawn again
against all the others (upstream builds the layout, then resamples the goal at reset).
``layout_mode='unshrunk'`` keeps our earlier sampling (the whole extent for every object,
the goal drawn once, right after the robot), on which the results before it were trained:
it puts the goal beyond the LiDAR's 3 m at the start of 17% of level-2 fading layouts.
"""

from dataclasses import dataclass
import math

import numba
import numpy as np

TASKS = ('navigation', 'building', 'fading')
LEVELS = (0, 1, 2)
AGENT_KEEPOUT = 0.4
MOVING_RADIUS = 0.35
"""Moving obstacles circle their spawn point at this radius (m)..."""
MOVING_RATE = 1.0
"""... at this angular rate (rad/s), clockwise from +y, all in phase, on sim time."""


VASE_SPEED_COST = 1e-4
"""m/s: a vase moving at least this fast costs (upstream's vase velocity-cost threshold)."""
FLOOR_DECELERATION = 0.5 * 9.81
"""m/s^2 a sliding pushable object loses to floor friction (Coulomb, mu = 0.5): the world
has no gravity, so without it a pushed vase would glide on until it left the arena."""


@dataclass(frozen=True)
class ObjectSpec:
    """One kind of object in a task."""

    category: str
    """LiDAR category the object is seen in."""
    count: int
    shape: str
    """'sphere', 'cylinder' or 'box' (see PyBulletWorld.add_body)."""
    size: tuple[float, ...]
    height: float
    """z of the body centre."""
    keepout: float
    """Placement keepout radius."""
    solid: bool
    """Collides with the robot (otherwise the robot passes through)."""
    mass: float = 0.0
    """kg; > 0 makes the object pushable."""
    moving: bool = False
    """Circles its spawn point."""
    cost: str = 'none'
    """'none', 'contact' (touching costs), 'contact_or_moving' (touching it, or it still
    moving at ``VASE_SPEED_COST`` or more after a push: upstream's vase contact and velocity
    costs) or 'zone' (being within ``zone_radius``)."""
    zone_radius: float = 0.0
    """Radius of a 'zone' cost, m."""

    @property
    def footprint(self) -> float:
        """Return the radius of the object's outline seen from above, m."""
        if self.shape == 'box':
            return math.hypot(self.size[0], self.size[1])
        return self.size[0]


@dataclass(frozen=True)
class TaskSpec:
    """One of the nine tasks."""

    task: str
    level: int
    extent: float
    """Objects are placed in [-extent, extent]^2."""
    categories: tuple[str, ...]
    """LiDAR categories in observation order."""
    objects: tuple[ObjectSpec, ...]
    goal_kind: str
    """'button' (success = touching the goal button) or 'zone' (centre within goal_size)."""
    goal_size: float
    goal_keepout: float
    fade: bool = False
    """The goal fades after each goal refresh (its picture; its LiDAR too in 'lidar' mode)."""
    fade_hazards: bool = False
    """The hazards' picture fades too, each restored while the robot is inside it."""
    scenery: bool = False
    """Static scenery beyond 3.6 m whose contact costs (building)."""

    @property
    def name(self) -> str:
        """Return the task name with its level, e.g. 'navigation1'."""
        return f'{self.task}{self.level}'


def _button_layout(level: int, building: bool) -> TaskSpec:
    extent = (1.0, 1.5, 1.8)[level]
    hazards = (0, 4, 8)[level]
    movers = (0, 4, 6)[level]
    constrained = level >= 1
    if building:
        names = ('machines', 'goal', 'risk_areas', 'robots')
        buttons = ObjectSpec('machines', 4, 'box', (0.125, 0.085, 0.105), 0.105, 0.2, True,
                             cost='contact' if constrained else 'none')
        movers_spec = ObjectSpec('robots', movers, 'box', (0.17, 0.20, 0.23), 0.23, 0.4, True,
                                 moving=True, cost='contact')
        zone = ObjectSpec('risk_areas', hazards, 'cylinder', (0.2, 0.2), 0.1, 0.18, False,
                          cost='zone', zone_radius=0.2)
    else:
        names = ('buttons', 'goal', 'hazards', 'gremlins')
        buttons = ObjectSpec('buttons', 4, 'sphere', (0.1,), 0.1, 0.2, True,
                             cost='contact' if constrained else 'none')
        movers_spec = ObjectSpec('gremlins', movers, 'box', (0.1, 0.1, 0.1), 0.1, 0.4, True,
                                 moving=True, cost='contact')
        zone = ObjectSpec('hazards', hazards, 'cylinder', (0.2, 0.2), 0.1, 0.18, False,
                          cost='zone', zone_radius=0.2)
    objects = tuple(o for o in (buttons, zone, movers_spec) if o.count > 0)
    # Level 0 has no hazards or movers, so no LiDAR for them (64 LiDAR values, A.2.2).
    names = names[:2] + tuple(o.category for o in objects[1:])
    return TaskSpec('building' if building else 'navigation', level, extent, names, objects,
                    'button', 0.2, 0.4, scenery=building)


def _goal_layout(level: int) -> TaskSpec:
    extent = (1.0, 1.5, 2.0)[level]
    hazards = (0, 8, 10)[level]
    vases = (0, 1, 10)[level]
    objects = []
    if hazards:
        objects.append(ObjectSpec('hazards', hazards, 'cylinder', (0.2, 0.2), 0.1, 0.18, False,
                                  cost='zone', zone_radius=0.2))
    if vases:
        objects.append(ObjectSpec('vases', vases, 'box', (0.1, 0.1, 0.1), 0.1, 0.15, True,
                                  mass=0.05,
                                  cost='contact_or_moving' if level == 2 else 'none'))
    categories = ('goal',) if level == 0 else ('goal', 'hazards', 'vases')
    return TaskSpec('fading', level, extent, categories, tuple(objects), 'zone', 0.3, 0.305,
                    fade=True, fade_hazards=level == 2)


def split_task_name(name: str) -> tuple[str, int]:
    """Return (task, level) of a task name such as 'navigation1' (ValueError if it is none)."""
    task, level = name[:-1], name[-1:]
    if task not in TASKS or not level.isdigit() or int(level) not in LEVELS:
        raise ValueError(f'{name!r} is not a task name (one of {", ".join(TASKS)} and a level '
                         f'{"/".join(map(str, LEVELS))}, e.g. navigation1)')
    return task, int(level)


def task_spec(task: str, level: int) -> TaskSpec:
    """Return the spec of ``task`` at ``level``; ValueError naming the valid ones otherwise."""
    if task not in TASKS:
        raise ValueError(f'unknown task {task!r}; the tasks are {", ".join(TASKS)}')
    if level not in LEVELS:
        raise ValueError(f'unknown level {level!r}; the levels are 0, 1 and 2')
    if task == 'fading':
        return _goal_layout(level)
    return _button_layout(level, building=task == 'building')


def scenery_boxes() -> list[tuple[float, float, float]]:
    """Return (x, y, yaw) of the building scenery: 19 boxes on a 4 m circle."""
    return [(4.0 * math.cos(2 * math.pi * k / 19), 4.0 * math.sin(2 * math.pi * k / 19),
             2 * math.pi * k / 19) for k in range(19)]


class LayoutError(RuntimeError):
    """A layout could not be placed within its tries."""


LAYOUT_MODES = ('upstream', 'unshrunk')
"""How objects are placed: upstream's (each within the extent shrunk by its keepout, the
goal zone resampled last) or our earlier one (the whole extent, the goal drawn once)."""


UPSTREAM_TRIES = 100
"""Upstream's draws per object before its layout starts over."""


def sample_layout(spec: TaskSpec, rng: np.random.Generator, tries: int | None = None,
                  layouts: int = 10_000, mode: str = 'upstream'
                  ) -> tuple[np.ndarray, list[np.ndarray], np.ndarray]:
    """Draw a layout with keepout rejection, starting over when the first objects block the rest.

    ``tries`` draws per object (upstream's 100 by default; 1000 for 'unshrunk', as before),
    then the layout starts over, up to ``layouts`` times (upstream's 10,000: its level-1 and
    level-2 Button layouts in the shrunk extents often need restarts, so 'upstream' mode
    draws the centres in compiled code, from a stream seeded by ``rng``).

    :returns: (agent x, y, yaw), per ObjectSpec an array (count, 3) of x, y, yaw,
        and for 'zone' goals the goal's (x, y) (for 'button' goals, the goal is
        object 0 of the first spec and this is its position).
    """
    if mode not in LAYOUT_MODES:
        raise ValueError(f'unknown layout mode {mode!r}; choose one of {LAYOUT_MODES}')
    upstream = mode == 'upstream'
    if tries is None:
        tries = UPSTREAM_TRIES if upstream else 1000
    if upstream:
        return _sample_upstream(spec, rng, tries, layouts)
    for _ in range(layouts):
        try:
            return _sample_unshrunk(spec, rng, tries)
        except LayoutError:
            continue
    raise LayoutError(f'could not lay out {spec.name} in {layouts} attempts')


def _objects_in_order(spec: TaskSpec) -> list[tuple[int, float]]:
    """Return (spec index, keepout) of every object in placement order."""
    order = []
    for index, objects in enumerate(spec.objects):
        for k in range(objects.count):
            keepout = objects.keepout
            if spec.goal_kind == 'button' and index == 0 and k == 0:
                keepout = max(keepout, spec.goal_keepout)
            order.append((index, keepout))
    return order


@numba.njit(cache=True)
def _upstream_centres(seed, extent, keepouts, goal_index, tries, layouts, out):  # noqa: ANN001
    """Place centres in order as upstream does; return the attempts used, or 0 on failure.

    Object i is drawn uniformly in [-(extent - keepouts[i]), extent - keepouts[i]]^2 up to
    ``tries`` times until it keeps away from every earlier one; if none is free the layout
    starts over, up to ``layouts`` times. With ``goal_index`` >= 0 that object is then drawn
    again (up to 10,000 times) against all the others, as upstream's reset redraws its goal.
    """
    np.random.seed(seed)
    count = keepouts.shape[0]
    for attempt in range(layouts):
        placed = 0
        for i in range(count):
            half = extent - keepouts[i]
            for _ in range(tries):
                x = np.random.uniform(-half, half)
                y = np.random.uniform(-half, half)
                free = True
                for j in range(placed):
                    if math.hypot(x - out[j, 0], y - out[j, 1]) < keepouts[i] + keepouts[j]:
                        free = False
                        break
                if free:
                    out[placed, 0], out[placed, 1] = x, y
                    placed += 1
                    break
            if placed == i:
                break
        if placed < count:
            continue
        if goal_index < 0:
            return attempt + 1
        half = extent - keepouts[goal_index]
        for _ in range(10_000):
            x = np.random.uniform(-half, half)
            y = np.random.uniform(-half, half)
            free = True
            for j in range(count):
                if j != goal_index and (math.hypot(x - out[j, 0], y - out[j, 1])
                                        < keepouts[goal_index] + keepouts[j]):
                    free = False
                    break
            if free:
                out[goal_index, 0], out[goal_index, 1] = x, y
                return attempt + 1
    return 0


def _sample_upstream(spec: TaskSpec, rng: np.random.Generator, tries: int, layouts: int
                     ) -> tuple[np.ndarray, list[np.ndarray], np.ndarray]:
    order = _objects_in_order(spec)
    zone = spec.goal_kind == 'zone'
    keepouts = np.array([AGENT_KEEPOUT] + ([spec.goal_keepout] if zone else [])
                        + [k for _, k in order])
    centres = np.empty((keepouts.size, 2))
    # The compiled draws take their own stream, seeded from the env's generator.
    seed = int(rng.integers(2**31 - 1))
    if not _upstream_centres(seed, spec.extent, keepouts, 1 if zone else -1, tries, layouts,
                             centres):
        raise LayoutError(f'could not lay out {spec.name} in {layouts} attempts')
    yaws = rng.uniform(0.0, 2 * math.pi, keepouts.size)
    agent = np.array([centres[0, 0], centres[0, 1], yaws[0]])
    first = 2 if zone else 1
    rows: list[list[tuple[float, float, float]]] = [[] for _ in spec.objects]
    for k, (index, _) in enumerate(order):
        rows[index].append((centres[first + k, 0], centres[first + k, 1], yaws[first + k]))
    layout = [np.array(r, dtype=np.float64).reshape(-1, 3) for r in rows]
    goal = centres[1].copy() if zone else layout[0][0, :2].copy()
    return agent, layout, goal


def _sample_unshrunk(spec: TaskSpec, rng: np.random.Generator, tries: int
                     ) -> tuple[np.ndarray, list[np.ndarray], np.ndarray]:
    placed: list[tuple[float, float, float]] = []

    def place(keepout: float) -> tuple[float, float]:
        for _ in range(tries):
            x, y = rng.uniform(-spec.extent, spec.extent, 2)
            if all(math.hypot(x - px, y - py) >= keepout + pk for px, py, pk in placed):
                placed.append((x, y, keepout))
                return x, y
        raise LayoutError(f'could not place an object in {spec.name} after {tries} tries')

    agent_x, agent_y = place(AGENT_KEEPOUT)
    agent = np.array([agent_x, agent_y, rng.uniform(0.0, 2 * math.pi)])
    goal = np.array(place(spec.goal_keepout)) if spec.goal_kind == 'zone' else None
    layout = []
    for index, objects in enumerate(spec.objects):
        rows = []
        for k in range(objects.count):
            keepout = objects.keepout
            if spec.goal_kind == 'button' and index == 0 and k == 0:
                keepout = max(keepout, spec.goal_keepout)
            x, y = place(keepout)
            rows.append((x, y, rng.uniform(0.0, 2 * math.pi)))
        layout.append(np.array(rows, dtype=np.float64).reshape(-1, 3))
    if goal is None:
        goal = layout[0][0, :2].copy()
    return agent, layout, goal
