"""
BagReader: read a rosbag2 MCAP bag (ours, ``ros2 bag record``'s or rosbags'), free of rclpy.

A bag is a folder with ``metadata.yaml`` and its ``.mcap`` files, a folder whose
recording was killed (no ``metadata.yaml``, an ``.mcap`` without its summary), or
a bare ``.mcap`` file. Files are read front to back, record by record, so a
truncated or corrupt file still yields every message before the damage;
:attr:`BagReader.damage` then says what was wrong and where, and the reader
commands print it and exit non-zero after using the readable part.
"""

from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
import struct
import zlib

from mcap.exceptions import EndOfFile, McapError
from mcap.records import Channel, DataEnd, Footer, Message, Schema
from mcap.stream_reader import StreamReader
from mcap_ros2.decoder import DecoderFactory

from reff_bags.rosbag2_metadata import METADATA_FILE, parse_qos_yaml, read_metadata, TopicInfo

_READ_ERRORS = (McapError, EOFError, struct.error, zlib.error, ValueError, KeyError,
                IndexError, OSError)


class BagError(ValueError):
    """A path that is not a readable bag at all."""


@dataclass(frozen=True)
class BagMessage:
    """One recorded message: where and when it was recorded, and its CDR bytes."""

    topic: str
    type_name: str
    log_time_ns: int
    publish_time_ns: int
    data: bytes


def bag_files(path: Path) -> tuple[list[Path], bool]:
    """Return the bag's .mcap files and whether its metadata.yaml exists; BagError if none."""
    path = Path(path)
    if path.is_file():
        if path.suffix != '.mcap':
            raise BagError(f'{path} is not an .mcap file')
        return [path], False
    if not path.is_dir():
        raise BagError(f'no bag at {path}')
    if (path / METADATA_FILE).is_file():
        try:
            info = read_metadata(path)
        except ValueError as error:
            raise BagError(str(error)) from error
        files = [path / name for name in info.files]
        missing = [str(f) for f in files if not f.is_file()]
        if missing:
            raise BagError(f'{path}/{METADATA_FILE} lists missing files: {", ".join(missing)}')
        return files, True
    files = sorted(path.glob('*.mcap'))
    if not files:
        raise BagError(f'{path} holds neither {METADATA_FILE} nor an .mcap file')
    return files, False


class BagReader:
    """Reads the messages of one bag, keeping what it learns of its topics."""

    def __init__(self, path: Path) -> None:
        """Locate the bag's files; BagError if ``path`` is not a bag."""
        self.path = Path(path)
        self.files, self.has_metadata = bag_files(self.path)
        self.topics: dict[str, TopicInfo] = {}
        if self.has_metadata:
            self.topics = {t.name: t for t in read_metadata(self.path).topics}
        self.damage: str | None = None
        self.messages_read = 0
        self.complete = True
        """False when a file ended without its footer (a killed recording)."""

    def learn_topics(self) -> dict[str, TopicInfo]:
        """Fill :attr:`topics` from the channels when there is no metadata.yaml."""
        if not self.topics:
            for _ in self.messages(set()):
                pass
            self.messages_read, self.damage, self.complete = 0, None, True
        return self.topics

    def messages(self, topics: set[str] | None = None) -> Iterator[BagMessage]:
        """Yield the bag's messages in file order, on ``topics`` or on all.

        Stops at the first damaged record of a file and says so in :attr:`damage`.
        """
        for path in self.files:
            yield from self._file_messages(path, topics)

    def _file_messages(self, path: Path, topics: set[str] | None) -> Iterator[BagMessage]:
        schemas: dict[int, Schema] = {}
        channels: dict[int, Channel] = {}
        finished = False
        with open(path, 'rb') as stream:
            records = StreamReader(stream, validate_crcs=True).records
            try:
                for record in records:
                    if isinstance(record, Message):
                        channel = channels.get(record.channel_id)
                        if channel is None:
                            raise McapError(f'message on unknown channel {record.channel_id}')
                        if topics is not None and channel.topic not in topics:
                            continue
                        schema = schemas.get(channel.schema_id)
                        self.messages_read += 1
                        yield BagMessage(channel.topic, schema.name if schema else '',
                                         record.log_time, record.publish_time, record.data)
                    elif isinstance(record, Schema):
                        schemas[record.id] = record
                    elif isinstance(record, Channel):
                        channels[record.id] = record
                        self._learn_topic(record, schemas.get(record.schema_id))
                    elif isinstance(record, (DataEnd, Footer)):
                        finished = True
            except _READ_ERRORS as error:
                what = ('the file ends inside a record (truncated)'
                        if isinstance(error, (EndOfFile, EOFError))
                        else f'{type(error).__name__}: {error}')
                self.damage = (f'{path} is damaged near byte {stream.tell()}: {what}; '
                               f'read {self.messages_read} messages before it')
                self.complete = False
                return
        if not finished:
            self.complete = False
            self.damage = (f'{path} ends without its summary (a recording that was killed?); '
                           f'read {self.messages_read} messages; run reff_bag_recover on it')

    def _learn_topic(self, channel: Channel, schema: Schema | None) -> None:
        if channel.topic in self.topics:
            return
        try:
            offered = parse_qos_yaml(channel.metadata.get('offered_qos_profiles', ''))
        except ValueError:
            offered = []
        self.topics[channel.topic] = TopicInfo(
            name=channel.topic, type_name=schema.name if schema else '',
            offered_qos_profiles=offered,
            type_description_hash=channel.metadata.get('topic_type_hash', ''))

    def schema_texts(self) -> dict[str, bytes]:
        """Return the schema text of each type in the bag (read from its first file)."""
        texts = {}
        with open(self.files[0], 'rb') as stream:
            try:
                for record in StreamReader(stream).records:
                    if isinstance(record, Schema):
                        texts.setdefault(record.name, record.data)
                    elif isinstance(record, (DataEnd, Footer)):
                        break
            except _READ_ERRORS:
                pass
        return texts


class MessageDecoder:
    """Decodes CDR bytes of any type in a bag from the bag's own schema text."""

    def __init__(self, reader: BagReader) -> None:
        """Prepare decoders lazily from the bag's schemas."""
        self._texts = reader.schema_texts()
        self._factory = DecoderFactory()
        self._decoders: dict[str, object] = {}

    def decode(self, message: BagMessage) -> object:
        """Return the decoded message (attributes named like the ROS fields)."""
        decoder = self._decoders.get(message.type_name)
        if decoder is None:
            text = self._texts.get(message.type_name)
            if text is None:
                raise BagError(f'no schema for {message.type_name} on {message.topic}')
            # The factory caches decoders by schema id: give each type its own.
            schema = Schema(id=len(self._decoders) + 1, name=message.type_name,
                            encoding='ros2msg', data=text)
            decoder = self._factory.decoder_for('cdr', schema)
            self._decoders[message.type_name] = decoder
        return decoder(message.data)
