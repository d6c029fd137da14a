# Hand-gesture jog vocabulary (Leap Motion): the six swipes and the hand STOP of
# Tsarouchi et al., "High level robot programming using body and hand gestures",
# §2 (../shared/papers/body-hand-gesture-vocabulary-decoder.md). The hand
# gestures "enable the same motions as the body gestures":
#
#   SWIPE_UP      one finger (index) swiped upwards                -> +x (as UP)
#   SWIPE_DOWN    one finger swiped downwards                      -> -x (as DOWN)
#   SWIPE_LEFT    two fingers (index, middle) right to left (-x)   -> +y (as LEFT)
#   SWIPE_RIGHT   two fingers left to right (+x)                   -> -y (as RIGHT)
#   SWIPE3_RIGHT  three fingers (index, middle, ring) left to right -> +z (as FORWARD)
#   SWIPE3_LEFT   three fingers right to left                      -> -z (as BACKWARD)
#   FIST          a held fist: the hand STOP                        -> STOP (drives off)
#   OPEN_PALM     five fingers extended, open hand held still for 1 s: the controller switches
#                 the arm that the jogs move (left → right → both), which the paper leaves to
#                 the robot side
#
# Choices where the paper is ambiguous:
# - It pairs "left to right and the opposite" with right and left without saying
#   which is which; we take a swipe's name from where the hand goes: SWIPE_LEFT
#   moves toward the user's left (-x) and jogs +y like the LEFT posture.
# - For the three-finger pair it only says "the same movements": left to right
#   is FORWARD (+z), right to left BACKWARD (-z), in the order the paper lists them.
# - Its hand STOP is "a static hand gesture" without a shape; we use a held fist.
# - A swipe is one discrete event, so its JOG carries ttl=1: the arm moves for
#   one second (at the session's speed) unless a STOP or HALT comes first.
#
# Directions are in the cell frame G: +x the user's right, +y away from the
# user, +z up. Swipe thresholds start from the Leap SDK's SwipeGesture
# defaults: 150 mm long, 1000 mm/s.

vocabulary: hand_jog
modality: hand
modes: [jog]
defaults:
  hold: 100ms
  release: 150ms
  grace: 200ms
  hold_period: 100ms
  min_length: 150mm      # Leap SDK default
  min_speed: 1000mm/s    # Leap SDK default
  within: 35deg          # cone around the swipe direction (disjoint for the 4 axes)
  max_duration: 800ms
  refractory: 300ms      # after any swipe of that hand
  return_window: 800ms   # the stroke back is not the opposite swipe

gestures:
  SWIPE_UP:
    kind: swipe
    fingers: 1
    extended: [index]
    direction: up

  SWIPE_DOWN:
    kind: swipe
    fingers: 1
    extended: [index]
    direction: down

  SWIPE_LEFT:
    kind: swipe
    fingers: 2
    extended: [index, middle]
    direction: left

  SWIPE_RIGHT:
    kind: swipe
    fingers: 2
    extended: [index, middle]
    direction: right

  SWIPE3_RIGHT:
    kind: swipe
    fingers: 3
    extended: [index, middle, ring]
    direction: right

  SWIPE3_LEFT:
    kind: swipe
    fingers: 3
    extended: [index, middle, ring]
    direction: left

  FIST:
    kind: hand_pose
    stop: true           # recognized in every mode and state, ahead of everything else
    description: a closed fist, held
    grab: [0.8, 1.0]
    curled: [index, middle]

  OPEN_PALM:
    kind: hand_pose
    description: open hand, five fingers extended, held still on purpose
    count: 5
    grab: [0.0, 0.2]
    # A deliberate act, not a hand that happens to be open: switching the arm changes what
    # the next swipe moves. Real Leap recordings open the hand for up to 0.84 s while doing
    # something else (HandSplay: a spread hand shown to the sensor; pinch, grab: 0.65 s,
    # 0.53 s), and a wave or a two-hand flap is open but moving. So: held for 1 s (a
    # dwell a person times on purpose; 'arming' feedback at every 20 %), with the palm
    # still: its drift over 0.2 s under 150 mm/s (a held hand drifts < 60 mm/s in the
    # recordings, tremor averaged out; a wave or flap runs at 0.3-1.5 m/s and is below
    # 150 mm/s only around its turning points, never for a second). Flag flips of up to
    # 80 ms (the Leap's extended flags drop out for a few frames) neither break nor count
    # towards the hold.
    hold: 1s
    still: 150mm/s
    flicker: 80ms
    progress: true

bindings:
  SWIPE_UP: "JOG arm={arm} axis=+x ttl=1"
  SWIPE_DOWN: "JOG arm={arm} axis=-x ttl=1"
  SWIPE_LEFT: "JOG arm={arm} axis=+y ttl=1"
  SWIPE_RIGHT: "JOG arm={arm} axis=-y ttl=1"
  SWIPE3_RIGHT: "JOG arm={arm} axis=+z ttl=1"
  SWIPE3_LEFT: "JOG arm={arm} axis=-z ttl=1"
  FIST: "STOP"
  OPEN_PALM: "@arm next" # switch the jogged arm: left → right → both → left
