"""The controller side's exception base.

Every exception the ``gesture_bridge`` package raises on purpose derives from
:class:`GestureBridgeError`, keeping its built-in base too (``ValueError`` for bad input,
``ConnectionError`` for a lost sensor), so an ``except ValueError`` elsewhere keeps its
meaning and an application can catch the whole side with one clause. The decoder side has
its own (:class:`decoder.errors.DecoderError`); the wire's :class:`decoder.protocol.ProtocolError`
is shared by both and belongs to neither.
"""

from __future__ import annotations


class GestureBridgeError(Exception):
    """Base of every exception of the external controller."""
