"""``lla command`` arguments, kept apart from :mod:`lla_tasks.lla.command` so that building
the CLI parser imports no torch/transformers (``lla --help`` stays instant)."""

from __future__ import annotations

import argparse

__all__ = ["add_command_arguments"]


def add_command_arguments(p: argparse.ArgumentParser) -> None:
    """``lla command`` arguments (the CLI adds ``--params``/``--set``/``-v`` itself)."""
    p.add_argument("text", help='the command, e.g. "wave with the right hand, then walk"')
    p.add_argument("--robot", default=None, help="unitree_g1 | booster_t1 (default: params)")
    p.add_argument("--samples", type=int, default=None, help="responses to sample (K)")
    p.add_argument("--seed", type=int, default=None, help="sampling and execution seed")
    p.add_argument("--unconstrained", action="store_true",
                   help="plain sampling, without the grammar-constrained decoding")
