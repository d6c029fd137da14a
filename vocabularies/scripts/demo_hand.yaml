# Every hand gesture once over the hand sensor, the hand resting between them.
# Swipes take their natural duration (about 0.3-0.4 s); poses are held. FIST (the hand
# STOP) comes last.
description: every hand gesture once (six swipes, OPEN_PALM, FIST), the hand resting between
performer: {seed: 2, hand: right}
steps:
  - gesture: idle, for: 1.0s
  - gesture: SWIPE_UP
  - gesture: idle, for: 0.8s
  - gesture: SWIPE_DOWN
  - gesture: idle, for: 0.8s
  - gesture: SWIPE_LEFT
  - gesture: idle, for: 0.8s
  - gesture: SWIPE_RIGHT
  - gesture: idle, for: 0.8s
  - gesture: SWIPE3_RIGHT
  - gesture: idle, for: 0.8s
  - gesture: SWIPE3_LEFT
  - gesture: idle, for: 0.8s
  - gesture: OPEN_PALM, for: 1.5s
  - gesture: idle, for: 0.8s
  - gesture: FIST, for: 0.8s
  - gesture: idle, for: 1.0s
