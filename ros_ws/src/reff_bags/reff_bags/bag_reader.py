"""
BagReader: read a rosbag2 MCAP bag (ours, ``ros2 bag record``'s or rosbags'), free of rclpy.

A bag is a folder with ``metadata.yaml`` and its ``.mcap`` files, a folder whose
recording was killed (no ``metadata.yaml``, an ``.mcap`` without its summary), or
a bare ``.mcap`` file. Files are read chunk by chunk (:mod:`reff_bags.mcap_scan`):
a damaged chunk is skipped and reading goes on with the next intact one, so every
intact message is used. :attr:`BagReader.losses` lists what was skipped and
:attr:`BagReader.damage` says it in words (chunks and messages lost, where, why);
the reader commands print it and exit non-zero after using every intact chunk.
"""

from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

from mcap.records import Channel, Schema
from mcap_ros2.decoder import DecoderFactory

from reff_bags.mcap_scan import Loss, McapScan, ScanMessage, summarise
from reff_bags.rosbag2_metadata import METADATA_FILE, parse_qos_yaml, read_metadata, TopicInfo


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
    """Reads the messages of one bag, keeping what it learns of its topics and its damage."""

    def __init__(self, path: Path) -> None:
        """Locate the bag's files; BagError if ``path`` is not a bag."""
        self.path = Path(path)
        self.files, self.has_metadata = bag_files(self.path)
        self.topics: dict[str, TopicInfo] = {}
        if self.has_metadata:
            self.topics = {t.name: t for t in read_metadata(self.path).topics}
        self.type_texts: dict[str, bytes] = {}
        """The schema text of each type met so far."""
        self.messages_read = 0
        self._scans: list[McapScan] = []
        self._some_topics = False

    @property
    def losses(self) -> list[Loss]:
        """What the last pass skipped so far, file by file (it grows while reading)."""
        return [loss for scan in self._scans for loss in scan.losses]

    @property
    def messages_lost(self) -> int:
        """Messages known to be lost in the last pass (a loss may not know its count)."""
        return sum(loss.messages or 0 for loss in self.losses)

    @property
    def chunks_lost(self) -> int:
        """Chunks known to be lost in the last pass."""
        return sum(loss.chunks or 0 for loss in self.losses)

    @property
    def complete(self) -> bool:
        """False when a file was damaged or ended without its summary (a killed recording)."""
        return not self.losses and all(scan.finished for scan in self._scans if scan.walked)

    @property
    def damage(self) -> str | None:
        """What was wrong with the bag in the last pass, in words; None if nothing."""
        return self.describe_damage()

    def describe_damage(self, hint: bool = True) -> str | None:
        """Return :attr:`damage`, with or without the advice to run reff_bag_recover."""
        parts = []
        unfinished = False
        for scan in self._scans:
            parts += [f'{scan.path}: {loss.describe()}' for loss in scan.losses]
            if scan.summary_damage:
                parts.append(f'{scan.path}: {scan.summary_damage}; read without it')
            if scan.walked and not scan.finished:
                unfinished = True
                if not any(loss.cut_off for loss in scan.losses):
                    parts.append(f'{scan.path} ends without its summary (a recording that '
                                 'was killed?)')
        if not parts:
            return None
        read = f'read {self.messages_read} messages'
        if self._some_topics:
            read += ' of the topics asked for'  # the losses count every topic's
        return ('; '.join(parts) + f'; {read}, {summarise(self.losses)}'
                + ('; run reff_bag_recover on it' if unfinished and hint else ''))

    def learn_topics(self) -> dict[str, TopicInfo]:
        """Fill :attr:`topics` from the channels when there is no metadata.yaml."""
        if not self.topics:
            for path in self.files:
                scan = McapScan(path)
                if scan.read_summary():
                    self._learn_structure(scan.records_of_summary())
                else:
                    self._learn_structure(scan.records(with_messages=False))
        return self.topics

    def _learn_structure(self, records: Iterator) -> None:
        schemas: dict[int, Schema] = {}
        for record in records:
            if isinstance(record, Schema):
                schemas[record.id] = record
                self.type_texts.setdefault(record.name, record.data)
            elif isinstance(record, Channel):
                self._learn_topic(record, schemas.get(record.schema_id))

    def messages(self, topics: set[str] | None = None) -> Iterator[BagMessage]:
        """Yield the intact messages in file order, on ``topics`` or on all.

        Damaged chunks are skipped; :attr:`losses` and :attr:`damage` say what was lost.
        """
        self.messages_read = 0
        self._scans = []
        self._some_topics = topics is not None
        for path in self.files:
            scan = McapScan(path)
            self._scans.append(scan)
            for record in scan.records():
                if isinstance(record, ScanMessage):
                    channel = record.channel
                    if topics is not None and channel.topic not in topics:
                        continue
                    schema = scan.schemas.get(channel.schema_id)
                    self.messages_read += 1
                    yield BagMessage(channel.topic, schema.name if schema else '',
                                     record.log_time, record.publish_time, record.data)
                elif isinstance(record, Schema):
                    self.type_texts.setdefault(record.name, record.data)
                elif isinstance(record, Channel):
                    self._learn_topic(record, scan.schemas.get(record.schema_id))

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
        """Return the schema text of each type in the bag (from the summaries, else a pass)."""
        for path in self.files:
            scan = McapScan(path)
            if scan.read_summary():
                records = scan.records_of_summary()
            else:
                records = scan.records(with_messages=False)
            for record in records:
                if isinstance(record, Schema):
                    self.type_texts.setdefault(record.name, record.data)
        return dict(self.type_texts)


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
