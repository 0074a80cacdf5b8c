"""
BagWriter: write serialized ROS 2 messages into a rosbag2 MCAP bag, free of rclpy.

The layout is what ``ros2 bag record`` (Jazzy) writes: ``<folder>/<name>_0.mcap``
with profile ``ros2``, one ``ros2msg`` schema per type holding the full
dependency text, ``cdr`` channels whose metadata carries ``offered_qos_profiles``
and ``topic_type_hash``, a ``rosbag2`` metadata record, and ``metadata.yaml``
(version 9) written on close. Messages go into uncompressed chunks that are
written out whenever they fill or :meth:`BagWriter.flush` is called, so a
process killed mid-recording loses at most the chunk it was filling
(``reff_bag_recover`` turns the rest back into a complete bag).
"""

import os
from pathlib import Path
import shutil

from mcap.well_known import MessageEncoding, Profile, SchemaEncoding
from mcap.writer import CompressionType, Writer
import yaml

from reff_bags.message_definitions import full_type_name, message_definition, type_hash
from reff_bags.rosbag2_metadata import BagInfo, metadata_dict, qos_yaml, TopicInfo, write_metadata

DEFAULT_CHUNK_SIZE = 256 * 1024
DEFAULT_MIN_FREE_BYTES = 16 * 1024 * 1024
LIBRARY = 'reff_bags'


def prepare_bag_folder(folder: Path, min_free_bytes: int = DEFAULT_MIN_FREE_BYTES) -> Path:
    """Create an empty bag folder, or raise ValueError saying why it cannot be written.

    Refuses an existing non-empty folder (a bag is never overwritten), a parent that
    is not a writable folder, and a file system with less than ``min_free_bytes`` free.
    """
    folder = Path(folder)
    if folder.exists() and (not folder.is_dir() or any(folder.iterdir())):
        raise ValueError(f'bag destination {folder} already exists; choose a new name')
    parent = folder.resolve().parent
    existing = parent
    while not existing.exists():
        existing = existing.parent
    if not existing.is_dir() or not os.access(existing, os.W_OK | os.X_OK):
        raise ValueError(f'bag destination {folder} is not writable: {existing} is not a '
                         'writable folder')
    free = shutil.disk_usage(existing).free
    if free < min_free_bytes:
        raise ValueError(f'bag destination {folder} has {free / 2**20:.1f} MiB free, less '
                         f'than the {min_free_bytes / 2**20:.1f} MiB required')
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise ValueError(f'cannot create bag folder {folder}: {error.strerror}') from error
    return folder


class BagWriter:
    """Writes one bag folder; register topics with :meth:`add_topic`, then :meth:`write`."""

    def __init__(self, folder: Path, chunk_size: int = DEFAULT_CHUNK_SIZE,
                 min_free_bytes: int = DEFAULT_MIN_FREE_BYTES,
                 custom_data: dict[str, str] | None = None) -> None:
        """Create the folder and the .mcap file; ValueError if the destination is unusable."""
        if chunk_size < 1024:
            raise ValueError(f'chunk_size must be at least 1024 bytes, got {chunk_size}')
        self.folder = prepare_bag_folder(Path(folder), min_free_bytes)
        self.file_name = f'{self.folder.name}_0.mcap'
        self.path = self.folder / self.file_name
        self.custom_data = custom_data
        try:
            self._stream = open(self.path, 'xb')
        except OSError as error:
            raise ValueError(f'cannot create {self.path}: {error.strerror}') from error
        self._writer = Writer(self._stream, chunk_size=chunk_size,
                              compression=CompressionType.NONE)
        self._writer.start(profile=Profile.ROS2, library=LIBRARY)
        self._schemas: dict[str, int] = {}
        self.topics: dict[int, TopicInfo] = {}
        self.message_count = 0
        self.start_ns: int | None = None
        self.end_ns = 0
        self.closed = False

    def add_topic(self, name: str, type_name: str, offered_qos_profiles: list[dict],
                  definition: bytes | None = None, digest: str | None = None) -> int:
        """Register a topic and return its channel id.

        The schema text and type hash are looked up among the installed interfaces
        unless given (as when copying another bag); ValueError for an unknown type.
        """
        type_name = full_type_name(type_name)
        schema_id = self._schemas.get(type_name)
        if schema_id is None:
            if definition is None:
                definition = message_definition(type_name).encode('utf-8')
            schema_id = self._writer.register_schema(
                name=type_name, encoding=SchemaEncoding.ROS2, data=definition)
            self._schemas[type_name] = schema_id
        if digest is None:
            digest = type_hash(type_name)
        channel_id = self._writer.register_channel(
            topic=name, message_encoding=MessageEncoding.CDR, schema_id=schema_id,
            metadata={'offered_qos_profiles': qos_yaml(offered_qos_profiles),
                      'topic_type_hash': digest})
        self.topics[channel_id] = TopicInfo(name=name, type_name=type_name,
                                            offered_qos_profiles=offered_qos_profiles,
                                            type_description_hash=digest)
        return channel_id

    def write(self, channel_id: int, data: bytes, log_time_ns: int,
              publish_time_ns: int | None = None) -> None:
        """Append one serialized message (CDR bytes) received at ``log_time_ns``."""
        topic = self.topics[channel_id]
        self._writer.add_message(channel_id=channel_id, log_time=log_time_ns, data=data,
                                 publish_time=log_time_ns if publish_time_ns is None
                                 else publish_time_ns, sequence=topic.message_count)
        topic.message_count += 1
        self.message_count += 1
        if self.start_ns is None or log_time_ns < self.start_ns:
            self.start_ns = log_time_ns
        self.end_ns = max(self.end_ns, log_time_ns)

    def flush(self) -> None:
        """Write out the chunk being filled, so that a killed process keeps it."""
        self._writer.flush()

    def info(self) -> BagInfo:
        """Return the bag's summary as metadata.yaml will hold it."""
        start = self.start_ns or 0
        return BagInfo(files=[self.file_name], topics=list(self.topics.values()),
                       starting_time_ns=start, duration_ns=max(0, self.end_ns - start),
                       message_count=self.message_count, custom_data=self.custom_data)

    def close(self) -> BagInfo:
        """Finish the .mcap (summary, footer) and write metadata.yaml; idempotent."""
        info = self.info()
        if self.closed:
            return info
        self.closed = True
        try:
            self._writer.add_metadata('rosbag2', {
                'serialized_metadata': yaml.safe_dump(metadata_dict(info), sort_keys=False)})
            self._writer.finish()
        finally:
            self._stream.close()
        write_metadata(self.folder, info)
        return info

    def __enter__(self) -> 'BagWriter':
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
