"""``uwoc_bag``: bag tools without ROS.

Usage::

    uwoc_bag recover BAG_DIR [--out DIR]    # complete a killed writer's bag (in place or a copy)
    uwoc_bag info BAG                       # files, topics, counts, whether a file is cut off
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
import sys

from uwoc_ros.bag.reader import bag_info
from uwoc_ros.bag.recover import recover_bag


def build_parser() -> argparse.ArgumentParser:
    """The ``uwoc_bag`` command line."""
    parser = argparse.ArgumentParser(prog='uwoc_bag', description='rosbag2 (MCAP) bag tools '
                                     'without ROS.')
    commands = parser.add_subparsers(dest='command', required=True)
    recover = commands.add_parser(
        'recover', help='rewrite a bag whose writer was killed as a complete, spec-valid bag',
        description='Rewrite every cut-off .mcap file of BAG_DIR with what is complete on '
                    'disk (data end, summary, footer) and write metadata.yaml for every file, '
                    'so that rosbag2, rosbags and the mcap tools read it. Complete files are '
                    'kept as they are.')
    recover.add_argument('bag_dir', help='the bag directory')
    recover.add_argument('--out', help='write the recovered bag to this directory and leave '
                         'BAG_DIR untouched (default: recover in place)')
    info = commands.add_parser('info', help='files, topics, counts; whether a file is cut off')
    info.add_argument('bag', help='a bag directory or .mcap file')
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``uwoc_bag``."""
    args = build_parser().parse_args(argv)
    try:
        if args.command == 'recover':
            print(recover_bag(args.bag_dir, args.out).format())
        else:
            print(bag_info(args.bag).format())
    except (ValueError, OSError) as error:
        print(f'uwoc_bag: error: {error}', file=sys.stderr)
        return 2
    return 0


if __name__ == '__main__':
    sys.exit(main())
