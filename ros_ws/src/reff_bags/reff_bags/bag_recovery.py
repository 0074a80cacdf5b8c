"""
reff_bag_recover: turn a killed or damaged recording back into a complete bag.

A recorder killed with SIGKILL leaves ``<name>_0.mcap`` without its summary and
no ``metadata.yaml``, often ending inside the chunk it was writing. This command
reads every intact chunk (a damaged one is skipped, and reading goes on with the
next), writes their messages with their schemas, QoS and type hashes into a new,
complete ``.mcap`` with ``metadata.yaml`` that keeps every topic of the source,
even one without messages, and keeps the damaged original beside it as
``<file>.damaged`` (or writes to ``--output``). It says what was lost and exits 1
when anything beyond an unfinished last chunk was. It works on any rosbag2 MCAP
bag, not only ours.
"""

import argparse
from dataclasses import dataclass
from pathlib import Path
import shutil
import sys
import tempfile

from reff_bags.bag_reader import BagError, BagReader
from reff_bags.bag_writer import BagWriter
from reff_bags.mcap_scan import Loss, summarise
from reff_bags.message_definitions import message_definition
from reff_bags.rosbag2_metadata import METADATA_FILE, TopicInfo


@dataclass
class Recovery:
    """What a recovery wrote and what it could not."""

    folder: Path
    messages: int
    topics: dict[str, int]
    """Messages written per topic, every topic of the source (0 for an empty one)."""
    damage: str | None
    losses: list[Loss]

    @property
    def lost_beyond_cut_off(self) -> bool:
        """Whether data was lost other than the unfinished last chunk of a killed recording."""
        return any(loss.lost_data and not loss.cut_off for loss in self.losses)


def _add_topic(writer: BagWriter, topic: TopicInfo, type_name: str, texts: dict[str, bytes]
               ) -> int:
    type_name = type_name or topic.type_name
    definition = texts.get(type_name)
    if definition is None:
        try:
            definition = message_definition(type_name).encode('utf-8')
        except ValueError:
            # Neither the bag nor this machine has the text: keep the topic, schema empty.
            definition = b''
    return writer.add_topic(topic.name, type_name, topic.offered_qos_profiles,
                            definition=definition, digest=topic.type_description_hash)


def copy_readable(reader: BagReader, output: Path) -> tuple[int, dict]:
    """Write every intact message of ``reader`` into a new bag; return (count, per topic).

    Topics without a readable message are written too (a channel with no messages).
    """
    reader.learn_topics()
    reader.schema_texts()  # the texts of every type, also of topics with no intact message
    writer = BagWriter(output, min_free_bytes=0)
    channels: dict[str, int] = {}
    try:
        for message in reader.messages():
            channel = channels.get(message.topic)
            if channel is None:
                channel = _add_topic(writer, reader.topics[message.topic], message.type_name,
                                     reader.type_texts)
                channels[message.topic] = channel
            writer.write(channel, message.data, message.log_time_ns, message.publish_time_ns)
        for name in sorted(set(reader.topics) - set(channels)):
            topic = reader.topics[name]
            if topic.type_name:  # a channel whose schema was lost cannot be written
                channels[name] = _add_topic(writer, topic, topic.type_name, reader.type_texts)
    finally:
        info = writer.close()
    return info.message_count, {t.name: t.message_count for t in info.topics}


def recover(bag: Path, output: Path | None = None) -> Recovery:
    """Recover ``bag`` in place (or into ``output``) and say what was lost.

    In place, the damaged file is kept as ``<file>.damaged`` and the bag folder ends
    up holding one complete ``<name>_0.mcap`` and ``metadata.yaml``; a bare .mcap
    file is recovered into the folder ``<stem>_recovered`` beside it.
    """
    bag = Path(bag)
    reader = BagReader(bag)
    if len(reader.files) != 1:
        raise BagError(f'{bag} has {len(reader.files)} .mcap files; recover them one at a time')
    damaged = reader.files[0]
    if output is None and bag.is_file():
        output = damaged.with_name(damaged.stem + '_recovered')  # a bare file has no folder
    if output is not None:
        count, topics = copy_readable(reader, output)
        return Recovery(Path(output), count, topics, reader.describe_damage(hint=False),
                        reader.losses)
    folder = bag
    with tempfile.TemporaryDirectory(dir=folder.parent, prefix='.recover_') as scratch:
        staged = Path(scratch) / folder.name
        count, topics = copy_readable(reader, staged)
        damaged.rename(damaged.with_name(damaged.name + '.damaged'))
        for item in staged.iterdir():
            target = folder / item.name
            if item.name == METADATA_FILE and target.exists():
                target.unlink()
            shutil.move(str(item), str(target))
    return Recovery(folder, count, topics, reader.describe_damage(hint=False), reader.losses)


def recover_bag(bag: Path, output: Path | None = None) -> tuple[Path, int, str | None]:
    """Recover ``bag`` like :func:`recover`; return (bag folder, messages, damage)."""
    result = recover(bag, output)
    return result.folder, result.messages, result.damage


def main(argv: list[str] | None = None) -> int:
    """Recover a bag; exit 0 when nothing but an unfinished last chunk was lost.

    1 when intact-looking data was lost (a damaged chunk), 2 when it could not be read.
    """
    parser = argparse.ArgumentParser(prog='reff_bag_recover', description=__doc__.strip()
                                     .splitlines()[0].split(': ', 1)[1])
    parser.add_argument('bag', type=Path, help='bag folder or .mcap file')
    parser.add_argument('-o', '--output', type=Path, default=None,
                        help='write the recovered bag here instead of in place')
    args = parser.parse_args(argv)
    try:
        result = recover(args.bag, args.output)
    except ValueError as error:
        print(f'reff_bag_recover: {error}', file=sys.stderr)
        return 2
    for loss in result.losses:
        print(f'reff_bag_recover: {loss.path.name}: {loss.describe()}')
    if not result.losses:
        print(f'reff_bag_recover: {result.damage or "the bag was complete"}')
    empty = sum(1 for count in result.topics.values() if count == 0)
    print(f'reff_bag_recover: wrote {result.messages} messages on '
          f'{len(result.topics)} topics ({empty} without messages) to {result.folder}')
    if result.lost_beyond_cut_off:
        print(f'reff_bag_recover: {summarise(result.losses)} in all, more than an unfinished '
              'last chunk: the bag was damaged, not only cut off', file=sys.stderr)
        return 1
    return 0


if __name__ == '__main__':
    sys.exit(main())
