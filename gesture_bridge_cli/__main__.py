"""``python -m gesture_bridge_cli``: the ``gesture-bridge`` console script."""

import sys

from gesture_bridge_cli.cli import main

sys.exit(main())
