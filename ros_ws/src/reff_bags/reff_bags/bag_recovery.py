"""
reff_bag_recover: turn a killed or damaged recording back into a complete bag.

A recorder killed with SIGKILL leaves ``<name>_0.mcap`` without its summary and
no ``metadata.yaml``. This command reads every message before the damage (all
complete chunks), writes them with their schemas, QoS and type hashes into a
new, complete ``.mcap`` with ``metadata.yaml``, and keeps the damaged original
beside it as ``<file>.damaged`` (or writes to ``--output``). It works on any
rosbag2 MCAP bag, not only ours.
"""

import argparse
from pathlib import Path
import shutil
import sys
import tempfile

from reff_bags.bag_reader import BagError, BagReader
from reff_bags.bag_writer import BagWriter
from reff_bags.rosbag2_metadata import METADATA_FILE


def copy_readable(reader: BagReader, output: Path) -> tuple[int, dict]:
    """Write every readable message of ``reader`` into a new bag; return (count, info)."""
    texts = reader.schema_texts()
    writer = BagWriter(output, min_free_bytes=0)
    channels: dict[str, int] = {}
    try:
        for message in reader.messages():
            channel = channels.get(message.topic)
            if channel is None:
                topic = reader.topics[message.topic]
                channel = writer.add_topic(
                    message.topic, message.type_name or topic.type_name,
                    topic.offered_qos_profiles, definition=texts.get(message.type_name),
                    digest=topic.type_description_hash)
                channels[message.topic] = channel
            writer.write(channel, message.data, message.log_time_ns, message.publish_time_ns)
    finally:
        info = writer.close()
    return info.message_count, {t.name: t.message_count for t in info.topics}


def recover_bag(bag: Path, output: Path | None = None) -> tuple[Path, int, str | None]:
    """Recover ``bag`` in place (or into ``output``); return (bag folder, messages, damage).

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
        count, _ = copy_readable(reader, output)
        return Path(output), count, reader.damage
    folder = bag
    with tempfile.TemporaryDirectory(dir=folder.parent, prefix='.recover_') as scratch:
        staged = Path(scratch) / folder.name
        count, _ = copy_readable(reader, staged)
        damaged.rename(damaged.with_name(damaged.name + '.damaged'))
        for item in staged.iterdir():
            target = folder / item.name
            if item.name == METADATA_FILE and target.exists():
                target.unlink()
            shutil.move(str(item), str(target))
    return folder, count, reader.damage


def main(argv: list[str] | None = None) -> int:
    """Recover a bag; exit 0 when it was recovered, 2 when it could not be read."""
    parser = argparse.ArgumentParser(prog='reff_bag_recover', description=__doc__.strip()
                                     .splitlines()[0].split(': ', 1)[1])
    parser.add_argument('bag', type=Path, help='bag folder or .mcap file')
    parser.add_argument('-o', '--output', type=Path, default=None,
                        help='write the recovered bag here instead of in place')
    args = parser.parse_args(argv)
    try:
        folder, count, damage = recover_bag(args.bag, args.output)
    except ValueError as error:
        print(f'reff_bag_recover: {error}', file=sys.stderr)
        return 2
    print(f'reff_bag_recover: {damage or "the bag was complete"}')
    print(f'reff_bag_recover: wrote {count} messages to {folder}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
