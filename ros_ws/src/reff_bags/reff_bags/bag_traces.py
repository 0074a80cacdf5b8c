"""
Step traces: a recorded run read from a bag as one :class:`StepTrace` row per stamp.

A stack bag holds ``reff/step`` records (:mod:`reff_ros.step_record`), ``reff/reward``
(R_eff, r_int and kappa as a Vector3) and ``scan/<category>`` LaserScans; a real
robot's bag holds one LaserScan topic and nothing else. :class:`RunLoader` picks the
topics and reads them into rows by stamp and, for re-scoring, the scans by stamp as
:class:`reff_reward.scan_set_reward.ScanReading` per category; :func:`split_episodes`
groups the rows into episodes. Damaged chunks are skipped by the :class:`BagReader`.
"""

from dataclasses import dataclass, fields
import math

from reff_bags.bag_reader import BagReader, MessageDecoder
from reff_reward.scan_set_reward import ScanReading
from reff_ros.conversions import time_to_ns
from reff_ros.step_record import read_record, STEP_FIELDS

LASER_SCAN = 'sensor_msgs/msg/LaserScan'
STEP_TOPIC = 'reff/step'
REWARD_TOPIC = 'reff/reward'


@dataclass
class StepTrace:
    """Everything known at one stamp of a run."""

    stamp_ns: int
    episode: int | None = None
    step: int | None = None
    """None on a stamp with no step record (a real robot's bag)."""
    episode_start: bool = False
    r_ext: float = 0.0
    success: bool = False
    terminated: bool = False
    truncated: bool = False
    goal_distance: float = math.nan
    goal_visible: bool | None = None
    x: float = math.nan
    y: float = math.nan
    yaw: float = math.nan
    r_eff: float = math.nan
    r_int: float = math.nan
    kappa: float = math.nan
    rescored: tuple[float, float, float, bool] | None = None
    """(R_eff, r_int, kappa, goal visible) recomputed from the scans."""


RECORD_FIELDS = tuple(key for key in STEP_FIELDS
                      if key in {f.name for f in fields(StepTrace)})
"""The keys of a ``reff/step`` record that a :class:`StepTrace` keeps."""


class RunLoader:
    """Reads a bag into :class:`StepTrace` rows (and the scans, when re-scoring)."""

    def __init__(self, reader: BagReader, scan_topic: str | None) -> None:
        """Pick the topics: step records, rewards and LaserScans."""
        self.reader = reader
        topics = reader.learn_topics()
        self.step_topic = next((t for t in topics if t.endswith(STEP_TOPIC)), None)
        self.reward_topic = next((t for t in topics if t.endswith(REWARD_TOPIC)), None)
        scans = sorted(t for t, info in topics.items() if info.type_name == LASER_SCAN)
        if scan_topic is not None:
            if scan_topic not in scans:
                raise ValueError(f'{scan_topic} is not a LaserScan topic of the bag; it has '
                                 f'{", ".join(scans) or "none"}')
            scans = [scan_topic]
        if self.step_topic is None:
            scans = scans[:1]
        self.scan_topics = scans
        self.categories = tuple(t.rsplit('/', 1)[-1] if '/scan/' in f'/{t}' else 'obstacles'
                                for t in scans)

    def load(self, with_scans: bool) -> tuple[dict[int, StepTrace], dict[int, dict]]:
        """Return the rows by stamp and, with ``with_scans``, the scans by stamp."""
        decoder = MessageDecoder(self.reader)
        wanted = {t for t in (self.step_topic, self.reward_topic) if t}
        if with_scans or self.step_topic is None:
            wanted.update(self.scan_topics)
        category_of = {t: i for i, t in enumerate(self.scan_topics)}
        rows: dict[int, StepTrace] = {}
        scans: dict[int, dict] = {}
        for message in self.reader.messages(wanted):
            decoded = decoder.decode(message)
            stamp = time_to_ns(decoded.header.stamp)
            if message.topic == self.step_topic:
                record = read_record(decoded)
                row = rows.setdefault(stamp, StepTrace(stamp))
                for key in RECORD_FIELDS:
                    if key in record:
                        setattr(row, key, record[key])
            elif message.topic == self.reward_topic:
                row = rows.setdefault(stamp, StepTrace(stamp))
                row.r_eff, row.r_int, row.kappa = (decoded.vector.x, decoded.vector.y,
                                                   decoded.vector.z)
            else:
                scans.setdefault(stamp, {})[category_of[message.topic]] = ScanReading.of(decoded)
        return rows, scans


def split_episodes(rows: list[StepTrace], stack: bool) -> list[list[StepTrace]]:
    """Group rows (in stamp order) into episodes: by record in a stack bag, else one."""
    if not stack:
        return [rows] if rows else []
    episodes: dict[int, list[StepTrace]] = {}
    for row in rows:
        if row.step is not None:
            episodes.setdefault(row.episode, []).append(row)
    return [episodes[k] for k in sorted(episodes)]
