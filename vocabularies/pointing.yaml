# Point and go (Leap Motion): the pointing paper's two gestures
# (../shared/papers/pointing-gestures-linear-hri.md, §5, Figure 6):
#
#   POINT    the index finger extended, the other fingers and the thumb curled, held
#            steady: the ray through two index joints (eq. 2-4) names a spot on a work
#            surface of the cell (vocabularies/cells/*.yaml). Sends nothing itself:
#            the controller's PointAndGo shows the pointed spot live (the paper's
#            visual feedback) while it is held.
#   PISTOL   the thumb extended while still pointing ("pistol", Figure 6b), out of a
#            steady POINT and held 300 ms: the command gesture. It confirms the spot PointAndGo has seen held steady
#            and sends one MOVE there (Figure 8). Without a steady target it sends
#            nothing and says why.
#
# The PISTOL binding is a template that only the pointing state machine can fill:
#   {target}    the pointed spot, "X Y Z" in metres in the robot's base frame (the cell
#               file maps G to the base, eq. 9), or "X Y Z frame=NAME";
#   {approach}  the approach distance for the pointed surface (m): the controller's
#               default above a table, the surface's own (e.g. 0 for a board, where
#               the target is put the surface's standoff in front of it instead);
#   {arm}       the controller's arm.
# The vocabulary loader validates it by substituting a sample target.
#
# POINT and PISTOL differ in the thumb only, so they never match the same frame.
# POINT's speed limit keeps it apart from the one-finger swipes of hand_jog.yaml, so
# both files load together (hand_jog's FIST is then the hand STOP; this file has no
# stop gesture of its own so that it merges with it).

vocabulary: pointing
modality: hand
defaults:
  hold: 150ms
  release: 150ms
  grace: 200ms
  hold_period: 100ms

gestures:
  POINT:
    kind: pointing
    description: index finger pointing, the other fingers and the thumb curled
    finger: index
    joints: [mcp, tip]     # the ray A -> B of eq. 2: index MCP to index tip
    thumb: curled          # the pistol (thumb out) is not pointing
    max_speed: 300mm/s     # a pointing hand is still; a one-finger swipe is not pointing
    steadiness: 4deg       # RMS wobble of the ray over the window
    window: 300ms
    hold: 200ms

  PISTOL:
    kind: hand_pose
    description: the pistol, thumb out while pointing (the confirm)
    extended: [index, thumb]
    curled: [middle, ring, pinky]
    max_speed: 300mm/s
    # A deliberate act: out of a steady POINT of the same hand (POINT active when the
    # thumb came out, or at most 200 ms before; one confirm per POINT), the thumb really
    # moving (its tip 20 mm or more from where it was while pointing, in palm coordinates:
    # a relaxed hand's thumb flag flips with the thumb where it was), and held 300 ms
    # (a Leap flag dropout lasts tens of ms; flips back of up to 60 ms are ridden out and
    # not counted).
    after: POINT
    within: 200ms
    travel: 20mm
    hold: 300ms
    flicker: 60ms
    progress: true

bindings:
  POINT: null                                          # PointAndGo gives live feedback
  PISTOL: "MOVE arm={arm} {target} approach={approach}"
