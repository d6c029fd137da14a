"""gesture-bridge: the external controller, from tracking frames to robot commands."""

__version__ = "0.1.0"

from gesture_bridge.tracking.filters import OneEuroFilter  # noqa: F401
