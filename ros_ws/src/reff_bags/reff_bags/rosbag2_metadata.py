"""
The rosbag2 (Jazzy) bag layout: ``metadata.yaml`` version 9 and offered-QoS text.

A bag is a folder ``<name>/`` holding ``<name>_0.mcap`` and ``metadata.yaml``.
QoS profiles are plain dicts here (the keys rosbag2 writes, enum values by name),
so that this module stays free of rclpy; :mod:`reff_bags.qos_profiles` turns them
into ``rclpy.qos.QoSProfile`` and back.
"""

from dataclasses import dataclass, field
from pathlib import Path

import yaml

METADATA_FILE = 'metadata.yaml'
METADATA_VERSION = 9
ROS_DISTRO = 'jazzy'
INFINITE_DURATION = {'sec': 9223372036, 'nsec': 854775807}
"""How rosbag2 writes an infinite (unset) deadline, lifespan or lease duration."""

# rosbag2 v8 and older wrote QoS enums as integers (rmw's values).
_V8_ENUMS = {
    'history': {0: 'system_default', 1: 'keep_last', 2: 'keep_all', 3: 'unknown'},
    'reliability': {0: 'system_default', 1: 'reliable', 2: 'best_effort', 3: 'unknown',
                    4: 'best_available'},
    'durability': {0: 'system_default', 1: 'transient_local', 2: 'volatile', 3: 'unknown',
                   4: 'best_available'},
    'liveliness': {0: 'system_default', 1: 'automatic', 3: 'manual_by_topic', 4: 'unknown',
                   5: 'best_available'},
}


def qos_yaml(profiles: list[dict]) -> str:
    """Return the v9 ``offered_qos_profiles`` text of a list of QoS dicts."""
    return yaml.safe_dump(profiles, sort_keys=False, default_flow_style=False)


def parse_qos_yaml(text: str) -> list[dict]:
    """Return the QoS dicts of an ``offered_qos_profiles`` text, v9 (names) or v8 (integers).

    Raises ValueError when the text is not a list of profiles.
    """
    if not text or not text.strip():
        return []
    profiles = yaml.safe_load(text)
    if not isinstance(profiles, list) or not all(isinstance(p, dict) for p in profiles):
        raise ValueError(f'offered_qos_profiles is not a list of profiles: {text[:80]!r}')
    return [_named_enums(p) for p in profiles]


def _named_enums(profile: dict) -> dict:
    named = dict(profile)
    for key, names in _V8_ENUMS.items():
        value = named.get(key)
        if isinstance(value, int):
            named[key] = names.get(value, 'unknown')
    return named


@dataclass
class TopicInfo:
    """One topic of a bag: what metadata.yaml says of it."""

    name: str
    type_name: str
    offered_qos_profiles: list[dict] = field(default_factory=list)
    type_description_hash: str = ''
    message_count: int = 0
    serialization_format: str = 'cdr'


@dataclass
class BagInfo:
    """The summary metadata.yaml holds."""

    files: list[str]
    topics: list[TopicInfo]
    starting_time_ns: int = 0
    duration_ns: int = 0
    message_count: int = 0
    custom_data: dict | None = None
    file_message_counts: list[int] = field(default_factory=list)


def metadata_dict(info: BagInfo) -> dict:
    """Return metadata.yaml's content (version 9, keys in rosbag2's order)."""
    counts = info.file_message_counts or [info.message_count] + [0] * (len(info.files) - 1)
    return {'rosbag2_bagfile_information': {
        'version': METADATA_VERSION,
        'storage_identifier': 'mcap',
        'duration': {'nanoseconds': int(info.duration_ns)},
        'starting_time': {'nanoseconds_since_epoch': int(info.starting_time_ns)},
        'message_count': int(info.message_count),
        'topics_with_message_count': [{
            'topic_metadata': {
                'name': topic.name, 'type': topic.type_name,
                'serialization_format': topic.serialization_format,
                'offered_qos_profiles': topic.offered_qos_profiles,
                'type_description_hash': topic.type_description_hash,
            },
            'message_count': int(topic.message_count),
        } for topic in info.topics],
        'compression_format': '',
        'compression_mode': '',
        'relative_file_paths': list(info.files),
        'files': [{
            'path': name,
            'starting_time': {'nanoseconds_since_epoch': int(info.starting_time_ns)},
            'duration': {'nanoseconds': int(info.duration_ns)},
            'message_count': int(count),
        } for name, count in zip(info.files, counts)],
        'custom_data': info.custom_data,
        'ros_distro': ROS_DISTRO,
    }}


def write_metadata(folder: Path, info: BagInfo) -> Path:
    """Write ``folder/metadata.yaml`` atomically (a rename), and return its path."""
    path = Path(folder) / METADATA_FILE
    scratch = path.with_suffix('.yaml.tmp')
    with open(scratch, 'w', encoding='utf-8') as stream:
        yaml.safe_dump(metadata_dict(info), stream, sort_keys=False, default_flow_style=False)
    scratch.replace(path)
    return path


def read_metadata(folder: Path) -> BagInfo:
    """Read ``folder/metadata.yaml`` (any version rosbag2 or rosbags writes); ValueError if bad."""
    path = Path(folder) / METADATA_FILE
    try:
        with open(path, encoding='utf-8') as stream:
            document = yaml.safe_load(stream)
        body = document['rosbag2_bagfile_information']
        topics = []
        for entry in body.get('topics_with_message_count') or []:
            meta = entry['topic_metadata']
            offered = meta.get('offered_qos_profiles') or []
            if isinstance(offered, str):
                offered = parse_qos_yaml(offered)
            topics.append(TopicInfo(
                name=meta['name'], type_name=meta['type'], offered_qos_profiles=offered,
                type_description_hash=meta.get('type_description_hash') or '',
                message_count=int(entry.get('message_count', 0)),
                serialization_format=meta.get('serialization_format', 'cdr')))
        return BagInfo(
            files=list(body['relative_file_paths']), topics=topics,
            starting_time_ns=int(body['starting_time']['nanoseconds_since_epoch']),
            duration_ns=int(body['duration']['nanoseconds']),
            message_count=int(body['message_count']),
            custom_data=body.get('custom_data'))
    except OSError as error:
        raise ValueError(f'cannot read {path}: {error.strerror}') from error
    except (yaml.YAMLError, KeyError, TypeError, AttributeError) as error:
        raise ValueError(f'{path} is not rosbag2 metadata: {error!r}') from error
