"""The ``robodiag-train`` console script."""

import argparse
import sys


def main(argv=None):
    parser = argparse.ArgumentParser(prog="robodiag-train", description=__doc__)
    parser.add_subparsers(dest="command")
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 0
    return 0


if __name__ == "__main__":
    sys.exit(main())
