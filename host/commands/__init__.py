"""Subcommands of ``mppi-accel``; each module defines ``register(subparsers)``.

:func:`add_fold_option` gives a command the ``--fold`` option of every command that builds an array.
"""

import argparse

__all__ = ["add_fold_option", "parse_fold"]

FOLD_HELP = ("fold the array's datapaths onto shared float units, e.g. addsub=4,mul=4,cmp=1 (kinds left out: "
             "0 units), a kind's unit latency after @ (addsub=4@4,mul=4@4,cmp=1; default: the maximum); "
             "default: spatial, one core per operation")


def parse_fold(text):
    """``--fold`` text -> :class:`hw.config.Fold` (``argparse`` type: a bad budget is a usage error naming it)."""
    from hw.config import Fold
    try:
        return Fold.parse(text)
    except ValueError as error:
        raise argparse.ArgumentTypeError(str(error)) from None


def add_fold_option(parser):
    """Add ``--fold BUDGET`` (``args.fold``: a :class:`hw.config.Fold` or ``None``) to ``parser``."""
    parser.add_argument("--fold", type=parse_fold, default=None, metavar="BUDGET", help=FOLD_HELP)
