"""The launcher: ``gesture-bridge SUBCOMMAND`` dispatches to either side of the wire.

Application layer (DESIGN.md §1): the command line (:mod:`.cli`) and the demos
(:mod:`.demo`). It may import both packages; neither imports it.
"""

from gesture_bridge_cli.cli import TOKEN_ENV, build_parser, main, resolve_token

__all__ = ["TOKEN_ENV", "build_parser", "main", "resolve_token"]
