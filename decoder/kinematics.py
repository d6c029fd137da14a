"""Robot kinematics on Pinocchio: find the URDF, build the model, TCP poses and Jacobians.

:class:`RobotModel` wraps a ``pinocchio.Model`` built from the URDF of a :class:`RobotConfig`
(kinematics only: no meshes, no geometry). It defines the *drive vector*: every actuated
joint of the config (arm joints and gripper joints) in ``node_id`` order, one entry per
CANopen drive. Joints of the model that the config does not actuate (e.g. Baxter's
``head_pan``) stay at their home value (or the model's neutral position). Pinocchio's
configuration vector ``q`` (size ``nq``) and the drive vector convert with
:meth:`RobotModel.drive_to_q` and :meth:`RobotModel.q_to_drive`.

Frames: poses and Jacobians are expressed in the config's ``base_frame`` (B), which must be
fixed to the model's root. The Jacobian is Pinocchio's ``LOCAL_WORLD_ALIGNED`` frame
Jacobian rotated into B: ``[v; ω] = J q̇`` with ``v`` the velocity of the tool frame's
origin (the TCP) and ``ω`` the angular velocity, both in B axes, linear rows first.
"""

from __future__ import annotations

import threading
from collections.abc import Mapping
from pathlib import Path

import numpy as np
import pinocchio as pin

from decoder.robot_config import RobotConfig
from decoder.robot_data import ENV_ROBOT_DATA, UrdfNotFoundError, find_urdf, robot_data_dirs

__all__ = [
    "ENV_ROBOT_DATA",
    "RobotModel",
    "UrdfNotFoundError",
    "condition_number",
    "find_urdf",
    "robot_data_dirs",
]


def condition_number(singular_values: np.ndarray) -> float:
    """κ = σmax/σmin of singular values sorted descending (inf when σmin is 0)."""
    smin = float(singular_values[-1])
    return float(singular_values[0]) / smin if smin > 0.0 else float("inf")


class RobotModel:
    """The kinematic model of a robot config (see the module docstring for frames and the
    drive vector).

    Attributes (all drive-vector arrays have length ``n_drive``, in ``node_id`` order):
    ``drive_joints`` (names), ``node_ids``, ``lower`` / ``upper`` (URDF position limits),
    ``velocity_limit`` (URDF or config override), ``acceleration_limit`` (config),
    ``home_drive`` (the home pose). ``model`` is the ``pinocchio.Model``.

    :meth:`tcp_pose` and :meth:`jacobian` are safe to call from any thread (each thread gets
    its own ``pinocchio.Data``); the servo loop uses :meth:`new_data` and the ``*_in``
    methods for speed.
    """

    def __init__(
        self,
        config: RobotConfig,
        urdf_path: Path | None = None,
        *,
        env: Mapping[str, str] | None = None,
    ) -> None:
        self.config = config
        if urdf_path is None:
            if config.model.urdf_path is not None:
                urdf_path = config.model.urdf_path
            else:
                assert config.model.description is not None
                urdf_path = find_urdf(config.model.description, config.model.urdf, env=env)
        self.urdf_path = Path(urdf_path)
        try:
            self.model: pin.Model = pin.buildModelFromUrdf(str(self.urdf_path))
        except (RuntimeError, ValueError) as exc:
            raise config.error(
                ("model",), f"cannot build a model from {self.urdf_path}: {exc}"
            ) from exc
        m = self.model
        self._local = threading.local()

        # -- frames
        if not m.existFrame(config.base_frame):
            raise config.error(
                ("base_frame",),
                f"base_frame: no frame {config.base_frame!r} in {self.urdf_path.name}",
            )
        self._base_fid = m.getFrameId(config.base_frame)
        if m.frames[self._base_fid].parentJoint != 0:
            raise config.error(
                ("base_frame",),
                f"base_frame: {config.base_frame!r} moves with joint "
                f"{m.names[m.frames[self._base_fid].parentJoint]!r}; it must be fixed to the root",
            )
        data = m.createData()
        pin.framesForwardKinematics(m, data, pin.neutral(m))
        world_M_base = data.oMf[self._base_fid]
        self.base_R_world: np.ndarray = world_M_base.rotation.T.copy()
        self.base_p_world: np.ndarray = -self.base_R_world @ world_M_base.translation
        self._base_identity = bool(
            np.allclose(self.base_R_world, np.eye(3), atol=1e-12)
            and np.allclose(self.base_p_world, 0.0, atol=1e-12)
        )

        # -- drive vector
        joints = config.actuated_joints()
        self.drive_joints: tuple[str, ...] = tuple(j.name for j in joints)
        self.node_ids: tuple[int, ...] = tuple(j.node_id for j in joints)
        self.n_drive = len(joints)
        self.drive_index: dict[str, int] = {n: i for i, n in enumerate(self.drive_joints)}
        paths = self._joint_paths()
        jids = []
        for name in self.drive_joints:
            jid = self._joint_id(name, paths[name])
            jids.append(jid)
        self._drive_jids = np.array(jids, dtype=int)
        self.drive_q_idx = np.array([m.idx_qs[j] for j in jids], dtype=int)
        self.drive_v_idx = np.array([m.idx_vs[j] for j in jids], dtype=int)
        self.lower = m.lowerPositionLimit[self.drive_q_idx].copy()
        self.upper = m.upperPositionLimit[self.drive_q_idx].copy()

        lim = config.limits
        vel = []
        for name, jid in zip(self.drive_joints, jids, strict=True):
            v = lim.joint_velocity.get(name, float(m.velocityLimit[m.idx_vs[jid]]))
            if not (np.isfinite(v) and v > 0.0):
                raise config.error(
                    paths[name],
                    f"joint {name!r} has no usable URDF velocity limit ({v}); set "
                    f"limits.joint_velocity.{name}",
                )
            vel.append(v)
        self.velocity_limit = np.array(vel)
        self.acceleration_limit = np.array([lim.acceleration_of(n) for n in self.drive_joints])

        # -- arms
        self.arms: tuple[str, ...] = tuple(config.arms)
        self._arm_drive_idx: dict[str, np.ndarray] = {}
        self._arm_v_idx: dict[str, np.ndarray] = {}
        self._tool_fid: dict[str, int] = {}
        for arm_name, arm in config.arms.items():
            if not m.existFrame(arm.tool_frame):
                raise config.error(
                    ("arms", arm_name, "tool_frame"),
                    f"arms.{arm_name}.tool_frame: no frame {arm.tool_frame!r} in "
                    f"{self.urdf_path.name}",
                )
            fid = m.getFrameId(arm.tool_frame)
            support = set(m.supports[m.frames[fid].parentJoint])
            for i, j in enumerate(arm.joints):
                if self._drive_jids[self.drive_index[j.name]] not in support:
                    raise config.error(
                        ("arms", arm_name, "joints", i, "name"),
                        f"arms.{arm_name}.joints[{i}]: joint {j.name!r} does not move tool "
                        f"frame {arm.tool_frame!r}",
                    )
            idx = np.array([self.drive_index[j.name] for j in arm.joints], dtype=int)
            self._arm_drive_idx[arm_name] = idx
            self._arm_v_idx[arm_name] = self.drive_v_idx[idx]
            self._tool_fid[arm_name] = fid
        self._gripper_drive_idx = {
            arm: np.array([self.drive_index[n] for n in g.joint_names], dtype=int)
            for arm, g in config.grippers.items()
        }
        for arm, g in config.grippers.items():
            idx = self._gripper_drive_idx[arm]
            for key, values in (("open", g.open), ("closed", g.closed)):
                v = np.asarray(values)
                if np.any(v < self.lower[idx] - 1e-9) or np.any(v > self.upper[idx] + 1e-9):
                    raise config.error(
                        ("grippers", arm, key),
                        f"grippers.{arm}.{key}: {list(values)} outside the URDF limits "
                        f"{self.lower[idx].tolist()}..{self.upper[idx].tolist()}",
                    )

        # -- home and the template q for non-actuated joints
        q0 = pin.neutral(m)
        margin = lim.joint_position_margin
        arm_joints = {n for a in config.arms.values() for n in a.joint_names}
        for name, value in config.home.items():
            if not m.existJointName(name):
                raise config.error(
                    ("home", name), f"home: no joint {name!r} in {self.urdf_path.name}"
                )
            jid = m.getJointId(name)
            if m.joints[jid].nq != 1:
                raise config.error(("home", name), f"home: joint {name!r} is not a 1-DoF joint")
            qi = m.idx_qs[jid]
            lo, hi = m.lowerPositionLimit[qi], m.upperPositionLimit[qi]
            pad = margin if name in arm_joints else 0.0
            if not lo + pad - 1e-9 <= value <= hi - pad + 1e-9:
                raise config.error(
                    ("home", name),
                    f"home.{name}: {value:g} is not inside the joint limits {lo:g}..{hi:g}"
                    + (f" minus the margin {margin:g}" if pad else ""),
                )
            q0[qi] = value
        self.q_template: np.ndarray = q0
        """Pinocchio q at home: drive joints at home, the other joints at home or neutral."""
        self.home_drive: np.ndarray = q0[self.drive_q_idx].copy()

    # ----------------------------------------------------------------- structure

    def _joint_paths(self) -> dict[str, tuple[str | int, ...]]:
        paths: dict[str, tuple[str | int, ...]] = {}
        for arm_name, arm in self.config.arms.items():
            for i, j in enumerate(arm.joints):
                paths[j.name] = ("arms", arm_name, "joints", i, "name")
        for arm_name, g in self.config.grippers.items():
            for i, j in enumerate(g.joints):
                paths[j.name] = ("grippers", arm_name, "joints", i, "name")
        return paths

    def _joint_id(self, name: str, path: tuple[str | int, ...]) -> int:
        m = self.model
        if not m.existJointName(name):
            known = ", ".join(m.names[1:])
            raise self.config.error(
                path, f"no joint {name!r} in {self.urdf_path.name} (joints: {known})"
            )
        jid = m.getJointId(name)
        jm = m.joints[jid]
        if jm.nq != 1 or jm.nv != 1:
            raise self.config.error(
                path,
                f"joint {name!r} is a {jm.shortname()} with nq={jm.nq}; only 1-DoF revolute or "
                "prismatic joints can be driven",
            )
        return jid

    def arm_drive_indices(self, arm: str) -> np.ndarray:
        """Indices into the drive vector of ``arm``'s joints, base to tip."""
        return self._arm_drive_idx[self._arm(arm)]

    def gripper_drive_indices(self, arm: str) -> np.ndarray:
        """Indices into the drive vector of the gripper joints of ``arm`` (empty if none)."""
        return self._gripper_drive_idx.get(self._arm(arm), np.zeros(0, dtype=int))

    def tool_frame_id(self, arm: str) -> int:
        return self._tool_fid[self._arm(arm)]

    def _arm(self, arm: str) -> str:
        if arm not in self._tool_fid:
            raise KeyError(f"unknown arm {arm!r} (arms: {', '.join(self.arms)})")
        return arm

    # ----------------------------------------------------------------- conversions

    def drive_to_q(self, q_drive: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """Pinocchio q (nq) from a drive vector; non-actuated joints from ``q_template``."""
        q_drive = np.asarray(q_drive, dtype=float)
        if q_drive.shape != (self.n_drive,):
            raise ValueError(f"drive vector must have shape ({self.n_drive},), got {q_drive.shape}")
        q = self.q_template.copy() if out is None else out
        q[self.drive_q_idx] = q_drive
        return q

    def q_to_drive(self, q: np.ndarray) -> np.ndarray:
        """Drive vector from a Pinocchio q (nq)."""
        q = np.asarray(q, dtype=float)
        if q.shape != (self.model.nq,):
            raise ValueError(f"q must have shape ({self.model.nq},), got {q.shape}")
        return q[self.drive_q_idx].copy()

    # ----------------------------------------------------------------- kinematics

    def new_data(self) -> pin.Data:
        """A fresh ``pinocchio.Data`` for the ``*_in`` methods (one per thread)."""
        return self.model.createData()

    def _data(self) -> pin.Data:
        data = getattr(self._local, "data", None)
        if data is None:
            data = self._local.data = self.model.createData()
        return data

    def update_in(self, data: pin.Data, q: np.ndarray) -> None:
        """Forward kinematics and joint Jacobians of q (nq) into ``data``, tool frames placed.

        After it, :meth:`tool_pose_in` and :meth:`jacobian_in` read ``data`` without
        recomputing.
        """
        pin.computeJointJacobians(self.model, data, q)
        for fid in self._tool_fid.values():
            pin.updateFramePlacement(self.model, data, fid)

    def tool_pose_in(self, data: pin.Data, arm: str) -> tuple[np.ndarray, np.ndarray]:
        """(base_R_tool 3×3, base_p_tool (m)) of ``arm`` from an updated ``data``."""
        m_wt = data.oMf[self._tool_fid[arm]]
        if self._base_identity:
            return m_wt.rotation.copy(), m_wt.translation.copy()
        rot = self.base_R_world @ m_wt.rotation
        return rot, self.base_R_world @ m_wt.translation + self.base_p_world

    def jacobian_in(self, data: pin.Data, arm: str) -> np.ndarray:
        """6×n_arm Jacobian of ``arm``'s TCP in the base frame from an updated ``data``."""
        j = pin.getFrameJacobian(
            self.model, data, self._tool_fid[arm], pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        )[:, self._arm_v_idx[arm]]
        if not self._base_identity:
            j[:3] = self.base_R_world @ j[:3]
            j[3:] = self.base_R_world @ j[3:]
        return j

    def tcp_pose(self, q: np.ndarray, arm: str) -> tuple[np.ndarray, np.ndarray]:
        """TCP pose of ``arm`` at Pinocchio q (nq): (xyz (3,) m, quat_xyzw (4,)) in base."""
        self._arm(arm)
        data = self._data()
        pin.framesForwardKinematics(self.model, data, np.asarray(q, dtype=float))
        rot, pos = self.tool_pose_in(data, arm)
        return pos, pin.Quaternion(rot).coeffs().copy()

    def tcp_pose_drive(self, q_drive: np.ndarray, arm: str) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`tcp_pose` of a drive vector (the positions the drives report)."""
        return self.tcp_pose(self.drive_to_q(q_drive), arm)

    def jacobian(self, q: np.ndarray, arm: str) -> np.ndarray:
        """6×n_arm TCP Jacobian of ``arm`` at Pinocchio q (nq), in base, linear rows first.

        Columns follow ``config.arms[arm].joints``.
        """
        self._arm(arm)
        data = self._data()
        pin.computeJointJacobians(self.model, data, np.asarray(q, dtype=float))
        return self.jacobian_in(data, arm)

    def condition(self, q: np.ndarray, arm: str) -> float:
        """Condition number κ = σmax/σmin of :meth:`jacobian` (MoveIt Servo's measure)."""
        return condition_number(np.linalg.svd(self.jacobian(q, arm), compute_uv=False))
