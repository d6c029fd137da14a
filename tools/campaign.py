"""The campaign's helper programs (``flood``, ``jogger``); the shared pieces of the campaign
tools live in :mod:`gesture_bridge_cli.bench.campaign`.

    python tools/campaign.py flood HOST PORT N hello|nohello [LINE]
    python tools/campaign.py jogger HOST PORT ARM AXIS TTL
"""

import sys

from gesture_bridge_cli.bench.campaign import main

if __name__ == "__main__":
    sys.exit(main())
