"""What odv makes of a robot's model file, checked before any scenario runs on it.

``odv robot MODEL --site NAME`` prints it (:func:`check_robot`, :meth:`RobotCheck.lines`):

* the joints odv controls, from the world to the flange, with what it reads from the file:
  the range, the torque limit, the damping and friction the controller compensates, the
  armature; and what it changed (a file adapted at its flange, odv.robot.mjcf);
* at a configuration q (the file's first keyframe, else its reference pose): where E is, the
  directions of E's twist the arm can render (the range of J: a planar arm renders three);
* the controller's model against the simulated plant: M(q) and c(q, q̇) on the controlled
  joints at q and three random joint rates, to :data:`MODEL_TOL` relative;
* the F/T sensor by statics: a 1 kg point mass 0.1 m along E's z axis, the arm held at rest
  by the plant's own gravity torques; the sensor must read the mass's weight in E and its
  moment about E, to :data:`STATICS_TOL` (the file's gravity; the sign and the frame of the
  sensor odv added are what this checks);
* what the plant has and the controller does not model: joint springs, tendons with a
  spring or a damper, equality constraints, fluid forces, contacts at q. Each is a force on
  the arm the controller will see as a disturbance.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass

import mujoco
import numpy as np
from numpy.typing import ArrayLike, NDArray

from odv import validation as val
from odv.errors import ParameterError
from odv.robot.model import RobotModel
from odv.sim.plant import Plant
from odv.spatial import so3_log

Array = NDArray[np.float64]

#: relative agreement of the controller's M and c with the plant's
MODEL_TOL = 1e-9
#: the sensor's reading of the held mass at rest against its weight (N, and N m)
STATICS_TOL = 1e-4
_MASS, _ARM = 1.0, 0.1  # the statics check's point mass (kg) and its distance along z_E (m)
_AXES = ("fx", "fy", "fz", "nx", "ny", "nz")


@dataclass(frozen=True)
class JointRow:
    name: str
    q_min: float
    q_max: float
    tau_max: float
    damping: float
    friction: float
    armature: float


@dataclass(frozen=True)
class RobotCheck:
    """What :func:`check_robot` found (SI units, radians)."""

    path: str
    site: str  #: the sensor's site (E), or the flange site or body a file was adapted at
    body: str  #: the flange: the body that carries E (odv's held object is fixed to it)
    adapted: tuple[str, ...]  #: what odv changed in the file (empty for odv's own kind)
    joints: tuple[JointRow, ...]
    q: Array
    q_from: str  #: where q came from
    p_OE: Array
    w_OE: Array  #: E's orientation as a rotation vector (rad)
    rendered: tuple[str, ...]  #: the components of E's twist in O the arm can produce at q
    manipulability: float
    hold_share: Array  #: each joint's gravity torque at q (nothing held) over its limit
    model_error: float  #: the largest relative error of M and c against the plant's
    statics_error: float  #: the largest error of the sensor's reading (N, N m)
    unmodelled: tuple[str, ...]

    @property
    def ok(self) -> bool:
        return self.model_error <= MODEL_TOL and self.statics_error <= STATICS_TOL

    def lines(self) -> list[str]:
        where = (f"the frame of the flange body {self.body!r}" if self.site == self.body
                 else f"site {self.site!r} on the flange body {self.body!r}")
        out = [f"{self.path}: {len(self.joints)} joints from the world to the flange; E is "
               f"{where}"]
        if self.adapted:
            out += ["adapted by odv:", *(f"  - {a}" for a in self.adapted)]
        out += ["", "| joint | range | torque limit | damping | friction | armature |",
                "|---|---|---|---|---|---|"]
        for j in self.joints:
            rng = ("unlimited" if not (np.isfinite(j.q_min) or np.isfinite(j.q_max))
                   else f"{j.q_min:.4g} .. {j.q_max:.4g}")
            out.append(f"| {j.name} | {rng} | {j.tau_max:.4g} | {j.damping:.4g} | "
                       f"{j.friction:.4g} | {j.armature:.4g} |")
        out += ["(ranges in rad or m, limits in N m or N, damping per rad/s or m/s, friction "
                "in N m or N, armature in kg m^2 or kg)", "",
                f"at q = {_vector(self.q)} ({self.q_from}):",
                f"  E at p_OE = {_vector(self.p_OE)} m, turned by {_vector(self.w_OE)} rad "
                "(rotation vector in O)",
                f"  rendered: {', '.join(self.rendered)} (manipulability "
                f"{self.manipulability:.3g})",
                f"  holding itself up takes {100 * self.hold_share.max():.0f} % of a joint's "
                f"torque limit ({self.joints[int(self.hold_share.argmax())].name}; "
                "what is left carries the object and the operator)",
                f"  the controller's M and c against the plant's: {self.model_error:.1e} "
                f"relative ({'within' if self.model_error <= MODEL_TOL else 'BEYOND'} "
                f"{MODEL_TOL:g})",
                f"  the F/T sensor, {_MASS:g} kg held {_ARM:g} m along z_E at rest: its weight "
                f"read to {self.statics_error:.1e} N, N m ("
                f"{'within' if self.statics_error <= STATICS_TOL else 'BEYOND'} "
                f"{STATICS_TOL:g})",
                "  not modelled by the controller (a disturbance to it): "
                + ("nothing" if not self.unmodelled else "; ".join(self.unmodelled))]
        return out


def _vector(x: Array) -> str:
    return "[" + ", ".join(f"{v:.4g}" for v in x) + "]"


def check_robot(path: str, site: str = "E", q: ArrayLike | None = None,
                seed: int = 0) -> RobotCheck:
    """Load ``path`` as a scenario would (``[robot] model`` and ``site``) and check it at
    ``q`` (module doc). Bad input raises :class:`ParameterError` before any check runs."""
    plant = Plant(path, site=site)
    robot = plant.robot
    nominal = RobotModel(robot.path, robot.joint_names, robot.site_name)
    m = plant.model
    q_from = "given"
    if q is None:
        if m.nkey:
            q = m.key_qpos[0][robot.qadr]
            q_from = f"keyframe {m.key(0).name or 0!r}"
        else:
            q = m.qpos0[robot.qadr]
            q_from = "the file's reference pose"
    q = val.finite_array("q", q, (robot.n,))
    if np.abs(q).max(initial=0.0) > 100.0:
        raise ParameterError("q", "must be joint positions within 100 rad (or m)", q)
    for name, x, lo, hi in zip(robot.joint_names, q, robot.q_min, robot.q_max, strict=True):
        if not lo <= x <= hi:  # the limit's constraint force would be in every check
            raise ParameterError("q", f"must be inside the joints' ranges ({name}: {x:g} is "
                                 f"outside {lo:g} .. {hi:g})", q.tolist())
    plant.reset(q, np.zeros(robot.n))

    rows = tuple(JointRow(name, float(lo), float(hi), float(t), float(b), float(f),
                          float(m.dof_armature[a]))
                 for name, lo, hi, t, b, f, a in zip(
                     robot.joint_names, robot.q_min, robot.q_max, robot.tau_max,
                     robot.viscous, robot.coulomb, robot.dadr, strict=True))
    st = nominal.evaluate(q)
    B = nominal.rendered_basis(q)
    axes = [i for i in range(6) if np.linalg.norm(B[i]) > 1e-6]
    rendered = (tuple(_AXES[i] for i in axes) if len(axes) == B.shape[1]
                else (f"{B.shape[1]} of the 6 directions, none along an axis of O alone",))
    JS = B.T @ st.J_OE_O
    w = float(np.sqrt(max(np.linalg.det(JS @ JS.T), 0.0)))
    unmodelled = _unmodelled(plant, q)
    model_error = _model_error(plant, nominal, q, seed)
    statics_error = _statics_error(plant, q)  # last: it changes the plant's object
    body = m.body(robot.body_id)
    if body.name == "object":  # odv's held object, fixed at E: the flange is its parent
        body = m.body(int(body.parentid[0]))
    return RobotCheck(
        path=robot.path, site=robot.site_name, body=body.name,
        adapted=_adapted(robot.path, site, robot.joint_names), joints=rows, q=q,
        q_from=q_from, p_OE=st.p_OE, w_OE=so3_log(st.R_OE), rendered=rendered,
        manipulability=w, hold_share=np.abs(st.c) / robot.tau_max,
        model_error=model_error, statics_error=statics_error,
        unmodelled=unmodelled)


def _model_error(plant: Plant, nominal: RobotModel, q: Array, seed: int) -> float:
    """max |x_nominal - x_plant| / max(|x_plant|, 1) over M and c (rates of 0.5 rad/s RMS)."""
    m, d = plant.model, plant.data
    r = plant.robot
    rng = np.random.default_rng(seed)
    M = np.zeros((m.nv, m.nv))
    ix = np.ix_(r.dadr, r.dadr)
    err = 0.0
    for qd in (np.zeros(r.n), *rng.normal(0.0, 0.5, (3, r.n))):
        d.qpos[r.qadr], d.qvel[:] = q, 0.0
        d.qvel[r.dadr] = qd
        mujoco.mj_forward(m, d)
        mujoco.mj_fullM(m, d, M)
        st = nominal.evaluate(q, qd)
        for a, b in ((st.M, M[ix]), (st.c, d.qfrc_bias[r.dadr])):
            err = max(err, float(np.max(np.abs(a - b)) / max(float(np.max(np.abs(b))), 1.0)))
    plant.reset(q, np.zeros(r.n))
    return err


def _statics_error(plant: Plant, q: Array) -> float:
    """The sensor's reading of a point mass held at rest against its weight, and its moment
    about E. The arm is held by the plant's own gravity torques after 0.5 s in which what
    else moves (a gripper's fingers settling into their servos) settles; the little that
    still shakes the flange is counted: the mass's own acceleration is in the expected force.
    """
    m, d = plant.model, plant.data
    plant.set_object_inertial(_MASS, [0.0, 0.0, _ARM], np.full(3, 1e-6), np.eye(3))
    plant.reset(q, np.zeros(plant.n))
    steps = max(1, round(0.25 / plant.physics_dt))
    for _ in range(2):
        plant.hold_still()
        plant.step(steps)
    plant.hold_still()
    mujoco.mj_rnePostConstraint(m, d)
    # [angular; linear] acceleration of E, in O, less gravity (MuJoCo's RNE starts from the
    # world accelerating at -g: at rest it reads +9.81 m/s^2 up)
    acc = np.zeros(6)
    mujoco.mj_objectAcceleration(m, d, mujoco.mjtObj.mjOBJ_SITE, m.site("E").id, acc, 0)
    R_OE, _ = plant.pose_OE()
    r_O = R_OE @ np.array([0.0, 0.0, _ARM])
    a_B = acc[3:] + np.cross(acc[:3], r_O)  # at rest: no centripetal term
    f = R_OE.T @ (_MASS * a_B)  # what the arm applies to the mass: m (a - g)
    expected = np.concatenate([f, np.cross([0.0, 0.0, _ARM], f)])
    err = float(np.max(np.abs(plant.sensor_wrench_E() - expected)))
    return err if not plant.has_warnings() else float("inf")


def _unmodelled(plant: Plant, q: Array) -> tuple[str, ...]:
    m, d = plant.model, plant.data
    r = plant.robot
    out = []
    for name, j, dof in zip(r.joint_names, r.joint_ids, r.dadr, strict=True):
        if m.jnt_stiffness[j] != 0.0:
            out.append(f"joint {name}'s spring ({m.jnt_stiffness[j]:.4g})")
        if hasattr(m, "dof_dampingpoly") and m.dof_dampingpoly[dof].any():
            out.append(f"joint {name}'s nonlinear damping")
    for name, a in zip(r.joint_names, r.actuator_ids, strict=True):
        if getattr(m, "actuator_damping", np.zeros(m.nu))[a] != 0.0:
            out.append(f"motor {m.actuator(a).name or a}'s damping (on joint {name})")
        if getattr(m, "actuator_delay", np.zeros(m.nu))[a] != 0.0:
            out.append(f"motor {m.actuator(a).name or a}'s delay")
    for t in range(m.ntendon):
        if m.tendon_stiffness[t] != 0.0 or m.tendon_damping[t] != 0.0:
            out.append(f"tendon {m.tendon(t).name or t}'s spring or damper")
    for e in range(m.neq):
        if m.eq_active0[e]:
            out.append(f"equality constraint {m.eq(e).name or e}")
    if m.opt.density > 0.0 or m.opt.viscosity > 0.0:
        out.append("fluid forces (the file's density or viscosity)")
    d.qpos[r.qadr], d.qvel[:] = q, 0.0
    mujoco.mj_forward(m, d)
    for c in d.contact[:d.ncon]:
        b1, b2 = (m.body(m.geom_bodyid[g]).name for g in c.geom)
        out.append(f"contact between {b1} and {b2}")
    return tuple(dict.fromkeys(out))


def _adapted(path: str, site: str, joints: tuple[str, ...]) -> tuple[str, ...]:
    """What odv.robot.mjcf changed in the file, read from the file as written."""
    if not path.endswith(".xml"):
        out = ["read from a URDF (odv.robot.urdf): torque motors at its effort limits, the "
               "held object and the F/T sensor added at the flange"]
        off = _off_chain(path, joints)
        if off:
            out.append("fixed at zero, off the flange's chain (no servo would hold them): "
                       + ", ".join(off))
        return tuple(out)
    spec = mujoco.MjSpec.from_file(path)
    if spec.body("object") is not None:
        return ()
    chain = [a for a in spec.actuators
             if a.trntype == mujoco.mjtTrn.mjTRN_JOINT and a.target in joints]
    servos = sum(1 for a in chain if a.biastype != mujoco.mjtBias.mjBIAS_NONE)
    floating = sum(1 for b in spec.bodies if b.gravcomp != 0.0)
    out = [f"the flange is {'site' if spec.site(site) is not None else 'body'} {site!r}",
           f"{len(joints)} torque motors at the file's limits ({servos} of the chain's "
           f"{len(chain)} actuators were servos)", "the keyframes' controls of those motors "
           "set to zero"]
    if floating:
        out.append(f"gravcomp removed from {floating} bodies (the motors carry their weight)")
    out.append("the held object and the F/T sensor added at E")
    return tuple(out)


def unmodelled_forces(plant: Plant, q: ArrayLike) -> tuple[str, ...]:
    """What the plant at ``q`` has that the controller does not model (module doc), one
    phrase each; the plant's state is left at ``q`` at rest."""
    return _unmodelled(plant, val.finite_array("q", q, (plant.n,)))


def _off_chain(path: str, joints: tuple[str, ...]) -> list[str]:
    """The URDF's movable joints that are not the controlled ones (between the world and the
    flange), which odv.robot.urdf fixes."""
    return [j.get("name", "") for j in ET.parse(path).getroot().iter("joint")
            if j.get("type", "fixed") != "fixed" and j.get("name") not in joints]
