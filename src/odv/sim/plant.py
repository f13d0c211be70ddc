"""The plant: a MuJoCo arm holding the object through its F/T sensor, the simulator's truth.

``Plant`` owns one ``MjModel``/``MjData`` pair, loaded from the robot's model file (the same
file the controller's nominal model reads, odv.robot; a robot is data). Per physics substep
it (optionally) asks the attached :class:`odv.sim.operator.Operator` for the grip wrench at H,
applies it to the object with ``xfrc_applied`` and calls ``mj_step``. Everything it returns is
*true*: the sensor models in :mod:`odv.sim.sensors` turn it into measurements.

The model file has the robot's joints and motors, a body ``object`` welded at the sensor
frame E with sites ``E``, ``B``, ``G``, ``H`` and the sensors ``ft_force``/``ft_torque`` at E
(odv/robot/models/README.md); :meth:`Plant.set_object_inertial` and :meth:`Plant.set_layout`
give it the scenario's real object.

Timing: after :meth:`step` (and :meth:`reset`) the data is forward-evaluated at the new state:
``q``, poses, twists, :meth:`sensor_wrench_E` and :meth:`operator_wrench_O` all refer to
``time``; the F/T reading uses the torques of the period just ended. See docs/testbed_model.md.
"""

from __future__ import annotations

import math
from typing import Protocol

import mujoco
import numpy as np
from numpy.typing import ArrayLike, NDArray

from odv import validation as val
from odv.errors import ParameterError
from odv.robot.model import RobotModel, model_path
from odv.sim.testbed import TestbedParams

Array = NDArray[np.float64]

__all__ = ["Plant", "GripOperator", "INTEGRATORS", "model_path", "Q0"]

Q0 = (0.0, 1.2, 0.9)  #: the SCARA's initial configuration in E1 and E2 (rad)
INTEGRATORS = ("implicitfast", "RK4", "implicit", "Euler")
SITES = ("E", "B", "H", "G")


class GripOperator(Protocol):
    """What the plant needs from an operator block (odv.sim.operator.Operator)."""

    def reset(self, p_OH: ArrayLike, R_OH: ArrayLike) -> None: ...

    def step(self, p_OH: Array, R_OH: Array, v_OH_O: Array, w_OH_O: Array) -> Array: ...

    def wrench(self, p_OH: Array, R_OH: Array, v_OH_O: Array, w_OH_O: Array) -> Array: ...


def _with_flange(path: str, testbed: TestbedParams) -> mujoco.MjModel:
    """The model of ``path`` with the object held through a torsional spring-damper at E (a
    hinge about ``testbed.flange_axis`` in E, at the object body's origin, which is E)."""
    spec = mujoco.MjSpec.from_file(path)
    body = spec.body("object")
    if body is None:
        raise ParameterError("robot", "the model needs a body 'object' for a compliant "
                             "flange", path)
    body.add_joint(name="flange", type=mujoco.mjtJoint.mjJNT_HINGE,
                   axis=list(testbed.flange_axis), pos=[0.0, 0.0, 0.0],
                   stiffness=testbed.flange_stiffness, damping=testbed.flange_damping,
                   limited=mujoco.mjtLimited.mjLIMITED_FALSE, armature=0.0,
                   frictionloss=0.0)
    return spec.compile()


def heading(R: ArrayLike) -> float:
    """Rotation about Z_O of a frame (atan2 of its X axis' horizontal components)."""
    M = np.asarray(R, dtype=float)
    return math.atan2(float(M[1, 0]), float(M[0, 0]))


def unwrap(angle: float, previous: float) -> float:
    """``angle`` shifted by a multiple of 2 pi to be nearest ``previous``."""
    return previous + (angle - previous + math.pi) % (2.0 * math.pi) - math.pi


class Plant:
    """A MuJoCo arm holding the object; the true robot, object and operator-grip physics.

    ``robot``: a packaged model name (``scara``, ``panda``, ``ur5e``) or an MJCF path.
    ``physics_dt``: MuJoCo timestep (s, default 0.5 ms). ``integrator``: ``implicitfast``
    (default, see docs/testbed_model.md), ``RK4``, ``implicit`` or ``Euler``. ``q0``: the
    initial joint positions (default: the model's keyframe ``home``, else its qpos0). ``site``:
    the sensor's site E (for a URDF: the flange link, odv.robot.urdf).
    """

    def __init__(
        self,
        robot: str = "scara",
        physics_dt: float = 0.0005,
        integrator: str = "implicitfast",
        q0: ArrayLike | None = None,
        testbed: TestbedParams | None = None,
        site: str = "E",
    ) -> None:
        self.physics_dt = val.positive("physics_dt", physics_dt, "s")
        integrator = val.one_of("integrator", integrator, INTEGRATORS)
        self.robot = RobotModel(robot, site=site, geometry=True)  # its own MjData
        self.model = m = self.robot.model
        self._qadr, self._dadr = self.robot.qadr, self.robot.dadr
        if testbed is not None and testbed.compliant_flange:
            self.model = m = _with_flange(self.robot.path, testbed)
            jids = [m.joint(name).id for name in self.robot.joint_names]
            self._qadr = np.array([m.jnt_qposadr[j] for j in jids], dtype=np.int64)
            self._dadr = np.array([m.jnt_dofadr[j] for j in jids], dtype=np.int64)
        m.opt.timestep = self.physics_dt
        m.opt.integrator = getattr(mujoco.mjtIntegrator, f"mjINT_{integrator.upper()}")
        self.data = mujoco.MjData(m)
        self.n = self.robot.n
        self._act = self.robot.actuator_ids
        self.tau_limit = np.array(self.robot.tau_max)
        try:
            self._body_obj = m.body("object").id
            self._site = {name: m.site(name).id for name in SITES}
            self._sens_f = int(m.sensor_adr[m.sensor("ft_force").id])
            self._sens_n = int(m.sensor_adr[m.sensor("ft_torque").id])
        except KeyError as err:
            raise ParameterError("robot", "the model needs a body 'object', sites E, B, H, G "
                                 "and sensors ft_force, ft_torque (odv/robot/models/README.md)",
                                 str(err)) from None
        self._wall = m.geom("wall").id if "wall" in [m.geom(i).name for i in range(m.ngeom)] \
            else None
        self.object_mass = float(m.body_mass[self._body_obj])
        if q0 is None:
            home = [k for k in range(m.nkey) if m.key(k).name == "home"]
            q0 = m.key(home[0]).qpos[self._qadr] if home else m.qpos0[self._qadr]
        self.q0 = val.finite_array("q0", q0, (self.n,))
        # preallocated work arrays for the hot path
        self._F_a_O = np.zeros(6)  # wrench at H in O applied during the last substep
        self._F_const = np.zeros(6)
        self._p_const: Array | None = None
        self._vel6 = np.zeros(6)
        self._F_m_E = np.zeros(6)
        self._operator: GripOperator | None = None
        self._phi = 0.0
        self.reset(self.q0)

    # ------------------------------------------------------------------ set-up
    def reset(self, q0: ArrayLike | None = None, qd0: ArrayLike | None = None) -> None:
        """Zero time, set joint positions ``q0`` (rad, default the plant's) and velocities
        ``qd0`` (rad/s)."""
        n = self.n
        q0 = self.q0 if q0 is None else val.finite_array("q0", q0, (n,))
        qd0 = np.zeros(n) if qd0 is None else val.finite_array("qd0", qd0, (n,))
        mujoco.mj_resetData(self.model, self.data)
        self.data.qpos[self._qadr] = q0
        self.data.qvel[self._dadr] = qd0
        self._F_a_O[:] = 0.0
        self._F_const[:] = 0.0
        self._p_const = None
        mujoco.mj_forward(self.model, self.data)
        self._phi = heading(self.data.site_xmat[self._site["E"]].reshape(3, 3))
        if self._operator is not None:
            self._operator.reset(self.site_position("H"), self.site_pose("H")[0])

    def hold_still(self) -> Array:
        """Set the motor torques to the plant's own gravity (and bias) torques at the current
        state, so that the arm is in equilibrium (the F/T sensor then reads the object at
        rest); returns them (N m)."""
        m, d = self.model, self.data
        mujoco.mj_forward(m, d)
        tau = np.clip(d.qfrc_bias[self._dadr], -self.tau_limit, self.tau_limit)
        d.ctrl[self._act] = tau
        mujoco.mj_forward(m, d)
        return tau.copy()

    def set_operator(self, operator: GripOperator | None) -> None:
        """Attach an operator block (called every substep) or detach it with ``None``.

        The operator is reset to the current grip pose (H's position and orientation).
        While attached, :meth:`set_operator_wrench` is ignored.
        """
        self._operator = operator
        if operator is not None:
            operator.reset(self.site_position("H"), self.site_pose("H")[0])

    def set_torque(self, tau: ArrayLike) -> None:
        """Motor torques (N m) for the next substeps; MuJoCo clips them to ``tau_limit``."""
        self.data.ctrl[self._act] = tau

    def set_operator_wrench(self, F_a_O: ArrayLike, p_OH: ArrayLike | None = None) -> None:
        """A constant operator wrench [f; n] (N, N m) in O axes, acting at H.

        With ``p_OH=None`` the wrench acts at the object's point H wherever it moves; with a
        point, at that fixed point in O (the moment arm then changes as the object moves).
        """
        self._F_const[:] = val.finite_array("F_a_O", F_a_O, (6,))
        self._p_const = None if p_OH is None else val.finite_array("p_OH", p_OH, (3,)).copy()

    def set_object_inertial(
        self, mass: float, p_EB_E: ArrayLike, inertia_B: ArrayLike, R_EB: ArrayLike
    ) -> None:
        """Replace the real object's mass (kg), centre of gravity p_EB_E (m, in E) and inertia
        ^B I_B about it (kg m^2, in B axes with B's orientation R_EB in E).

        The object body's frame is E, so MuJoCo's ``body_ipos`` is p_EB_E; the inertia is
        diagonalised (principal axes -> ``body_iquat``). Geoms (looks, contacts) are unchanged.
        """
        from odv.spatial import quat_from_R

        m = val.positive("object.mass", mass, "kg")
        p = val.finite_array("object.p_EB_E", p_EB_E, (3,))
        I_E = np.asarray(R_EB, float) @ val.inertia("object.inertia_B", inertia_B) \
            @ np.asarray(R_EB, float).T
        moments, axes = np.linalg.eigh(I_E)
        if np.linalg.det(axes) < 0.0:
            axes[:, 0] = -axes[:, 0]
        b = self._body_obj
        self.model.body_mass[b] = m
        self.model.body_ipos[b] = p
        self.model.body_inertia[b] = moments
        self.model.body_iquat[b] = quat_from_R(axes)
        self.model.body_sameframe[b] = mujoco.mjtSameFrame.mjSAMEFRAME_NONE
        self.object_mass = m
        d = self.data
        qpos, qvel = d.qpos.copy(), d.qvel.copy()
        mujoco.mj_setConst(self.model, d)  # computed at qpos0, which it leaves in d.qpos
        d.qpos[:], d.qvel[:] = qpos, qvel
        mujoco.mj_forward(self.model, d)

    def set_layout(self, R_EB: ArrayLike, p_EB_E: ArrayLike, R_EG: ArrayLike,
                   p_EG_E: ArrayLike, p_EH_E: ArrayLike) -> None:
        """Place the object's sites: B (its centre of gravity), G (the virtual object's frame)
        and H (the operator's grip, with G's axes), all seen from E (m)."""
        from odv.spatial import quat_from_R

        m = self.model
        for name, R, p in (("B", R_EB, p_EB_E), ("G", R_EG, p_EG_E), ("H", R_EG, p_EH_E)):
            i = self._site[name]
            m.site_pos[i] = val.finite_array(f"p_E{name}_E", p, (3,))
            m.site_quat[i] = quat_from_R(np.asarray(R, dtype=float))
            # a site placed at its body's origin lets MuJoCo skip site_pos/site_quat
            m.site_sameframe[i] = mujoco.mjtSameFrame.mjSAMEFRAME_NONE
        mujoco.mj_forward(m, self.data)

    def enable_wall(self, enabled: bool = True, p_OW: ArrayLike | None = None) -> None:
        """Let the wall geom touch the object's geoms (and optionally move it to ``p_OW``)."""
        if self._wall is None:
            raise ParameterError("wall", "this robot's model has no wall geom")
        aff = 2 if enabled else 0
        self.model.geom_conaffinity[self._wall] = aff
        # MuJoCo's broad phase also filters on the per-body OR of the geoms' bits
        self.model.body_conaffinity[self.model.geom_bodyid[self._wall]] = aff
        if p_OW is not None:
            mocap = self.model.body_mocapid[self.model.geom_bodyid[self._wall]]
            self.data.mocap_pos[mocap] = val.finite_array("p_OW", p_OW, (3,))
        mujoco.mj_forward(self.model, self.data)

    # ------------------------------------------------------------------ stepping
    def step(self, n_substeps: int = 1) -> None:
        """Advance ``n_substeps`` physics steps, applying the operator's grip each substep.

        Each substep: kinematics at the current state (``mj_step1``), the operator's grip
        wrench from H's motion, ``xfrc_applied``, then dynamics, sensors and integration
        (``mj_step2``). At the end a ``mj_forward`` evaluates the new state, so poses, twists,
        the F/T sensor and the operator wrench all refer to ``time`` (with the torques of the
        period just ended).
        """
        m, d = self.model, self.data
        for _ in range(n_substeps):
            mujoco.mj_step1(m, d)
            self._track_heading()
            self._apply_operator(advance=True)
            mujoco.mj_step2(m, d)
        mujoco.mj_step1(m, d)
        self._track_heading()
        self._apply_operator(advance=False)
        mujoco.mj_forward(m, d)

    def _track_heading(self) -> None:
        self._phi = unwrap(heading(self.data.site_xmat[self._site["E"]].reshape(3, 3)),
                           self._phi)

    def _apply_operator(self, advance: bool) -> None:
        """Compute the operator wrench at the current (kinematics-evaluated) state, set xfrc."""
        m, d = self.model, self.data
        iH = self._site["H"]
        p_OH = d.site_xpos[iH]
        if self._operator is not None:
            mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_SITE, iH, self._vel6, 0)
            # mj_objectVelocity returns [w; v] in world axes
            args = (p_OH, d.site_xmat[iH], self._vel6[3:6], self._vel6[0:3])
            if advance:
                self._F_a_O[:] = self._operator.step(*args)
            else:
                self._F_a_O[:] = self._operator.wrench(*args)
            p_app = p_OH
        else:
            self._F_a_O[:] = self._F_const
            p_app = p_OH if self._p_const is None else self._p_const
        # xfrc_applied is [f; n] at the body's centre of mass (xipos), world axes
        xfrc = d.xfrc_applied[self._body_obj]
        xfrc[:3] = self._F_a_O[:3]
        xfrc[3:] = self._F_a_O[3:] + np.cross(p_app - d.xipos[self._body_obj], self._F_a_O[:3])

    # ------------------------------------------------------------------ state
    @property
    def q(self) -> Array:
        """Joint positions (rad)."""
        return self.data.qpos[self._qadr].copy()

    @property
    def qd(self) -> Array:
        """Joint velocities (rad/s)."""
        return self.data.qvel[self._dadr].copy()

    @property
    def time(self) -> float:
        return float(self.data.time)

    @property
    def phi_E(self) -> float:
        """Heading of E (and of the object) about Z_O (rad), unwrapped since the reset (for
        the SCARA, q1 + q2 + q3)."""
        return self._phi

    @property
    def tau_applied(self) -> Array:
        """The motor torques MuJoCo actually applied (after clipping), N m."""
        return self.data.actuator_force[self._act].copy()

    def site_position(self, name: str) -> Array:
        return self.data.site_xpos[self._site[name]].copy()

    def site_pose(self, name: str) -> tuple[Array, Array]:
        """(R_O<name>, p_O<name>) of site E, B, H or G."""
        i = self._site[name]
        return self.data.site_xmat[i].reshape(3, 3).copy(), self.data.site_xpos[i].copy()

    def pose_OE(self) -> tuple[Array, Array]:
        return self.site_pose("E")

    def pose_OB(self) -> tuple[Array, Array]:
        return self.site_pose("B")

    def pose_OH(self) -> tuple[Array, Array]:
        return self.site_pose("H")

    def pose_OG(self) -> tuple[Array, Array]:
        """Pose of the object-fixed point G (= C at the start of a run)."""
        return self.site_pose("G")

    def twist_OB_O(self) -> Array:
        """[v_OB_O; w_OB_O]: velocity of point B and the object's angular velocity, in O."""
        v = np.zeros(6)
        mujoco.mj_objectVelocity(
            self.model, self.data, mujoco.mjtObj.mjOBJ_SITE, self._site["B"], v, 0
        )
        return np.concatenate([v[3:], v[:3]])

    def sensor_wrench_E(self) -> Array:
        """True ^E F_m = [f; n]: wrench the robot applies to the object at E, in E axes.

        MuJoCo's force/torque sensors at site E (on the child body "object") report, in the
        site frame, the wrench the parent (link 3, i.e. the robot) exerts on the child, with the
        moment taken about the site: the statics test in tests/test_sim_plant.py checks this
        sign against the object's weight, and the dynamics test against Newton-Euler.
        """
        s = self.data.sensordata
        self._F_m_E[:3] = s[self._sens_f : self._sens_f + 3]
        self._F_m_E[3:] = s[self._sens_n : self._sens_n + 3]
        return self._F_m_E.copy()

    def operator_wrench_O(self) -> Array:
        """True operator wrench [f; n] at H in O axes applied in the last substep (N, N m)."""
        return self._F_a_O.copy()

    def operator_wrench_H(self) -> Array:
        """True ^H F_a: the operator's wrench at H in H axes (the ground truth of eq. 25)."""
        R_OH = self.data.site_xmat[self._site["H"]].reshape(3, 3)
        return np.concatenate([R_OH.T @ self._F_a_O[:3], R_OH.T @ self._F_a_O[3:]])

    def warnings(self) -> dict[str, int]:
        """MuJoCo's warning counters by name (all zero in a healthy run)."""
        return {
            name: int(self.data.warning[int(w)].number)
            for name, w in mujoco.mjtWarning.__members__.items()
            if name != "mjNWARNING"
        }

    def has_warnings(self) -> bool:
        return any(int(self.data.warning[i].number) for i in range(len(self.data.warning)))

    def state_is_finite(self) -> bool:
        d = self.data
        return bool(np.isfinite(d.qpos).all() and np.isfinite(d.qvel).all())
