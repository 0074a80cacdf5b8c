"""
reff_bag_info: say what a bag holds, like ``ros2 bag info``, and whether it is damaged.

Counts every message by reading the files through (so it also checks them),
and prints the duration, each topic's type, count and offered reliability.
"""

import argparse
from collections import Counter
from pathlib import Path
import sys

from reff_bags.bag_reader import BagError, BagReader


def main(argv: list[str] | None = None) -> int:
    """Print the bag's summary; exit 1 if it is damaged, 2 if it is not a bag."""
    parser = argparse.ArgumentParser(prog='reff_bag_info', description=__doc__.strip()
                                     .splitlines()[0].split(': ', 1)[1])
    parser.add_argument('bag', type=Path, help='bag folder or .mcap file')
    args = parser.parse_args(argv)
    try:
        reader = BagReader(args.bag)
    except BagError as error:
        print(f'reff_bag_info: {error}', file=sys.stderr)
        return 2
    counts: Counter[str] = Counter()
    first = last = None
    for message in reader.messages():
        counts[message.topic] += 1
        first = message.log_time_ns if first is None else min(first, message.log_time_ns)
        last = message.log_time_ns if last is None else max(last, message.log_time_ns)
    duration = 0.0 if first is None else (last - first) * 1e-9
    print(f'bag:       {args.bag}')
    print(f'files:     {", ".join(f.name for f in reader.files)}'
          f'{"" if reader.has_metadata else " (no metadata.yaml)"}')
    print(f'duration:  {duration:.3f} s')
    print(f'messages:  {sum(counts.values())}')
    width = max((len(name) for name in reader.topics), default=5)
    for name in sorted(reader.topics):
        topic = reader.topics[name]
        offered = topic.offered_qos_profiles
        reliability = offered[0].get('reliability', '?') if offered else 'not recorded'
        print(f'  {name:<{width}}  {counts[name]:7d}  {topic.type_name:<36} {reliability}')
    if reader.damage:
        print(f'reff_bag_info: {reader.damage}', file=sys.stderr)
        return 1
    return 0


if __name__ == '__main__':
    sys.exit(main())
