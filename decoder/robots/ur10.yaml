# Universal Robots UR10: one 6-DoF arm, no gripper (example-robot-data): the robot of the
# Leap/UR10 client-server paper (../shared/papers/leap-client-server-ur10.md).
# Units: metres, seconds, radians. Frames: base = UR's "base" frame (as on the pendant:
# the URDF base_link turned 180° about z), tool = "tool0" (the flange).
name: ur10
model:
  description: ur_description
  urdf: urdf/ur10_robot.urdf
base_frame: base

arms:
  arm:
    tool_frame: tool0
    joints:
      - {name: shoulder_pan_joint, node_id: 1}
      - {name: shoulder_lift_joint, node_id: 2}
      - {name: elbow_joint, node_id: 3}
      - {name: wrist_1_joint, node_id: 4}
      - {name: wrist_2_joint, node_id: 5}
      - {name: wrist_3_joint, node_id: 6}

# Elbow up, tool pointing straight down (tool x = base x) at (0.55, 0.16, 0.57) m;
# kappa = 5.6, every joint >= 1.2 rad inside its limits (the UR5 home: same joint angles).
home:
  shoulder_pan_joint: 3.1416
  shoulder_lift_joint: -1.8
  elbow_joint: 1.9
  wrist_1_joint: -1.6708
  wrist_2_joint: -1.5708
  wrist_3_joint: -1.5708

limits:
  joint_position_margin: 0.1        # rad
  joint_velocity: {}                # rad/s; URDF: 2.16 (base, shoulder), 3.15 (elbow), 3.2 (wrist)
  joint_acceleration: 4.0           # rad/s², every joint
  max_linear_speed: 0.25            # m/s: ISO 10218-1 reduced speed
  max_angular_speed: 1.0            # rad/s
  linear_acceleration: 1.0          # m/s²
  angular_acceleration: 4.0         # rad/s²
  halt_distance: 0.05               # m

singularity:
  decelerate: 17.0
  halt: 30.0
  damping: 0.05
  damping_onset: 0.04

servo_rate_hz: 500
default_speed_override: 0.20
default_jog_ttl: 0.1

user_frames:
  # A fixture on the table, turned 30° about z and 0.1 m below the base origin.
  fixture:
    xyz: [0.40, 0.20, -0.10]
    quat: [0.0, 0.0, 0.25881904510252074, 0.9659258262890683]

drives:
  following_error_window: 0.1
  lag_time_constant: 0.01
  # SDO bring-up at start (decoder/can/bringup.py): each drive's identity is checked
  # against an EDS (eds: PATH relative to this file; absent: the shipped simulated drive's,
  # decoder/can/gesture_bridge_drive.eds), then mode 8, PDO mappings, heartbeat are written.
  heartbeat_ms: 100                 # producer heartbeat 0x1017, ms; lost after 3 periods
  sdo_timeout: 0.3                  # s to wait for each SDO response

# Task primitives: the single arm does the "bimanual" ones alone. The UR10 has no torso
# joint: ROTATE swings the tool about the base z axis (pivot: base), turning it with it.
# No gripper: OPEN_GRIPPERS / CLOSE_GRIPPERS / GRIP are refused.
primitives:
  approach:  {axis: [0, 0, -1], distance: 0.08, speed: 1.0}
  move_away: {axis: [0, 0, 1], distance: 0.08, speed: 1.0}
  insert:    {frame: fixture, axis: [0, 0, -1], distance: 0.03, speed: 0.4}
  extract:   {frame: fixture, axis: [0, 0, 1], distance: 0.03, speed: 0.4}
  rotate:    {angle: 0.2618, pivot: base, speed: 1.0}          # 15°
