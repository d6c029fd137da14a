"""The launcher: ``gesture-bridge SUBCOMMAND`` dispatches to either side of the wire.

Application layer (DESIGN.md §1): the command line (:mod:`.cli`) and the demos
(:mod:`.demo`). It may import both packages; neither imports it. ``__version__`` is the
installed distribution's (package metadata), read when first asked for.
"""

from gesture_bridge_cli.cli import TOKEN_ENV, build_parser, main, resolve_token

__all__ = ["TOKEN_ENV", "__version__", "build_parser", "main", "resolve_token"]

DISTRIBUTION = "gesture-bridge"


def version() -> str:
    """The installed gesture-bridge's version, from its package metadata."""
    from importlib.metadata import PackageNotFoundError
    from importlib.metadata import version as dist_version

    try:
        return dist_version(DISTRIBUTION)
    except PackageNotFoundError:
        return "unknown (not installed: pip install -e .)"


def __getattr__(name: str) -> str:
    if name == "__version__":
        return version()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
