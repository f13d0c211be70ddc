"""A robot is data: an MJCF file with named joints and a site E where the F/T sensor sits.

:class:`RobotModel` loads the file into a nominal ``MjModel``/``MjData`` pair of its own (the
controller's model; a simulated plant builds another from the same file). It reads the
joints' position limits, the actuators' torque limits and the nominal viscous and Coulomb
friction from the file, and evaluates the kinematics and dynamics at E with MuJoCo's
functions (odv.robot.kernel), from Python (:meth:`evaluate`) or from compiled code.

The packaged models (``odv.robot.models``): ``scara`` (the paper's planar SCARA holding the
rod), ``panda`` (7 joints, Franka Panda / FR3 class), ``ur5e`` (6 joints, UR5e class). Any
other MJCF loads by path, and so does a URDF (odv.robot.urdf adds the object, the sensor and
the motors; ``site`` then names the flange link, by default the last link of the chain).

Conventions a model file follows (the packaged ones' README): each controlled joint is a
hinge or slide driven by one ``<motor>`` (gear 1, ``ctrlrange`` = the torque limit) and no
other actuator (a tendon over it, sites it moves apart: refused by name); the site E is on
the body that carries the held object (by default the body of site ``E``).
"""

from __future__ import annotations

import copy
import math
import os
import sys
from importlib import resources
from pathlib import Path
from typing import NamedTuple

import mujoco
import numpy as np
from numpy.typing import ArrayLike, NDArray

from odv.arrays import float_array, writable
from odv.errors import ParameterError
from odv.robot import kernel as RK
from odv.robot.mjcf import adapt_arm
from odv.robot.mujoco_c import KINEMATICS, function_address, no_log_file

no_log_file()

Array = NDArray[np.float64]

__all__ = ["RobotModel", "RobotState", "model_path", "packaged_models"]


def packaged_models() -> list[str]:
    """Names of the robot models shipped with odv."""
    folder = resources.files("odv.robot") / "models"
    return sorted(p.name[:-4] for p in folder.iterdir() if p.name.endswith(".xml"))


def model_path(name_or_path: str) -> str:
    """A packaged model's file (``"panda"``), or an MJCF or URDF path, checked to exist."""
    packaged = resources.files("odv.robot") / "models" / f"{name_or_path}.xml"
    if packaged.is_file():
        return str(packaged)
    p = Path(name_or_path)
    if p.suffix in (".xml", ".urdf") and p.is_file():
        return str(p)
    if p.suffix in (".xml", ".urdf"):
        raise ParameterError("model", f"no such {'URDF' if p.suffix == '.urdf' else 'MJCF'} "
                             "file", name_or_path)
    names = ", ".join(packaged_models())
    raise ParameterError("model", f"not an MJCF or URDF file or a packaged model ({names})",
                         name_or_path)


class RobotState(NamedTuple):
    """The robot at one joint state (copies), as :meth:`RobotModel.evaluate` returns it."""

    p_OE: Array  # (3,) m
    R_OE: Array  # (3, 3)
    V_OE_O: Array  # (6,) twist of E in O, [v; w] (m/s, rad/s)
    J_OE_O: Array  # (6, n) geometric Jacobian of E in O, [linear; angular]
    Jdot_qd: Array  # (6,) J_dot qd (m/s^2, rad/s^2)
    M: Array  # (n, n) joint-space mass matrix (kg m^2), armature included
    c: Array  # (n,) bias C(q, qd) qd + g(q) (N m)


class RobotModel:
    """The nominal model of a robot arm from an MJCF file.

    ``joints``: names of the controlled joints in order (default: the joints the model's
    motors drive, in actuator order). ``site``: the sensor frame E. ``geometry``: keep the
    file's geoms (a simulated plant needs them; a controller's model does not, and
    ``mj_kinematics`` places every geom at every evaluation: about 0.27 us of the SCARA's
    0.41, 0.5 us on the 7-joint arm). Without it the geoms, contact pairs and sensors, the
    sites other than ``site`` and the mocap bodies are left out when the bodies' inertials
    do not come from the geoms (as in the packaged models), which leaves every body's mass
    and inertia as they were. ``object_body``: a body
    rigidly attached at E whose inertial is the held object's nominal one (set with
    :meth:`set_object_inertial`); by default the body that carries site E if it is welded to
    its parent, else none.
    """

    def __init__(self, path: str = "scara", joints: tuple[str, ...] | None = None,
                 site: str = "E", geometry: bool = False) -> None:
        self.path = model_path(path)
        #: the ``site`` it was loaded with (the sensor's site, or the flange odv adapted the
        #: file at): ``RobotModel(r.path, r.joint_names, r.site_name)`` loads it again
        self.site_name = site
        if self.path.endswith(".urdf"):  # the flange link named by ``site`` carries E
            from odv.robot.urdf import load_urdf

            self.model = load_urdf(self.path, None if site == "E" else site)
            site = "E"
        else:
            try:
                self.model, site, chain = _load_mjcf(self.path, geometry, site)
            except ParameterError:  # odv's own rules (odv.robot.mjcf)
                raise
            except ValueError as err:  # MuJoCo's parser: one line
                raise ParameterError("model", f"MuJoCo cannot load it: {err}".splitlines()[0],
                                     self.path) from None
            joints = chain if joints is None else joints
        m = self.model
        self.data = mujoco.MjData(m)
        try:
            self.site_id = m.site(site).id
        except KeyError:
            raise ParameterError("site", "no such site, nor a body of that name (the flange)",
                                 site) from None
        self.body_id = int(m.site_bodyid[self.site_id])
        motors = [a for a in range(m.nu)
                  if int(m.actuator_trntype[a]) == int(mujoco.mjtTrn.mjTRN_JOINT)]
        if joints is None:
            jids = [int(m.actuator_trnid[a, 0]) for a in motors]
        else:
            jids = []
            for name in joints:
                try:
                    jids.append(m.joint(name).id)
                except KeyError:
                    raise ParameterError("joints", "no such joint", name) from None
        if not jids:
            raise ParameterError("model", "has no joint driven by a motor", self.path)
        driven = [int(m.actuator_trnid[a, 0]) for a in motors]
        twice = sorted({m.joint(j).name for j in driven if driven.count(j) > 1})
        if twice:
            raise ParameterError("model", "a joint may have one motor only", twice)
        for j in jids:
            if int(m.jnt_type[j]) not in (int(mujoco.mjtJoint.mjJNT_HINGE),
                                        int(mujoco.mjtJoint.mjJNT_SLIDE)):
                raise ParameterError("joints", "must be hinge or slide joints",
                                     m.joint(j).name)
        self.joint_ids = np.array(jids, dtype=np.int64)
        self.joint_names = tuple(m.joint(j).name for j in jids)
        self.n = n = len(jids)
        self.qadr = np.array([m.jnt_qposadr[j] for j in jids], dtype=np.int64)
        self.dadr = np.array([m.jnt_dofadr[j] for j in jids], dtype=np.int64)
        self.actuator_ids = np.full(n, -1, dtype=np.int64)
        for a in motors:
            j = int(m.actuator_trnid[a, 0])
            if j in jids:
                self.actuator_ids[jids.index(j)] = a
        if (self.actuator_ids < 0).any():
            missing = [self.joint_names[i] for i in np.flatnonzero(self.actuator_ids < 0)]
            raise ParameterError("joints", "every joint needs a motor", missing)
        own = {int(a) for a in self.actuator_ids}
        for a in range(m.nu):  # another actuator on a controlled joint: a force odv's
            j = -1 if a in own else _joint_acted_on(m, a, set(jids))  # model does not know
            if j >= 0:
                raise ParameterError("model", f"actuator {m.actuator(a).name or a} acts on "
                                     f"the controlled joint {m.joint(j).name} (a joint, a "
                                     "tendon over it, or sites it moves apart): a controlled "
                                     "joint is driven by its motor only", self.path)
        self.tau_max = self._torque_limits()
        limited = m.jnt_limited[jids].astype(bool)
        rng = m.jnt_range[jids]
        self.q_min = np.where(limited, rng[:, 0], -np.inf)
        self.q_max = np.where(limited, rng[:, 1], np.inf)
        self.viscous = np.array(m.dof_damping[self.dadr])
        self.coulomb = np.array(m.dof_frictionloss[self.dadr])
        #: the safe stop's joint deceleration (rad/s^2) and jerk (rad/s^3) limits, one per
        #: joint, from the file's <custom> numerics odv_stop_joint_accel and _jerk (a robot's
        #: datasheet limits); None when the file has none (odv.safety.supervisor)
        self.stop_joint_accel = self._numeric("odv_stop_joint_accel")
        self.stop_joint_jerk = self._numeric("odv_stop_joint_jerk")
        #: the joint speed limits (rad/s, one per joint; the file's <numeric>
        #: odv_joint_speed_max, a robot's datasheet limits), None when the file has none
        self.qd_max = self._numeric("odv_joint_speed_max")
        for arr in (self.tau_max, self.q_min, self.q_max, self.viscous, self.coulomb):
            arr.setflags(write=False)
        offsets, size = RK.layout(n, m.nv)
        d = self.data
        addresses = [function_address(f) for f in KINEMATICS] + [
            m._address, d._address, d.qpos.ctypes.data, d.qvel.ctypes.data,
            d.site_xpos.ctypes.data, d.site_xmat.ctypes.data]
        # the kernels' integers (addresses among them: not to be written). Writable, as every
        # integer array odv's kernels take: a read-only one is another type to numba, and
        # compiled again for it (about 20 s of odv compile) and called on a slower path
        self.RI = np.array([n, m.nv, m.nq, m.nsite, self.site_id, self.body_id, *addresses,
                            *offsets, *self.qadr, *self.dadr], dtype=np.int64)
        self.RW = np.zeros(size)

    def _numeric(self, name: str) -> Array | None:
        """The file's <numeric name=...> with one value > 0 per joint, or None."""
        m = self.model
        i = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_NUMERIC, name)
        if i < 0:
            return None
        a = int(m.numeric_adr[i])
        x = np.array(m.numeric_data[a:a + int(m.numeric_size[i])], dtype=float)
        if x.shape != (self.n,) or not (np.isfinite(x) & (x > 0)).all():
            raise ParameterError(name, f"must be {self.n} values > 0, one per joint "
                                 f"({self.path})", x.tolist())
        x.setflags(write=False)
        return x

    def _torque_limits(self) -> Array:
        m = self.model
        lim = np.empty(self.n)
        for i, a in enumerate(self.actuator_ids):
            if abs(m.actuator_gear[a, 0] - 1.0) > 1e-12:
                raise ParameterError("model", "motors must have gear 1",
                                     m.actuator(a).name)
            if not m.actuator_ctrllimited[a]:
                raise ParameterError("model", "every motor needs a ctrlrange (its torque limit)",
                                     m.actuator(a).name)
            lo, hi = m.actuator_ctrlrange[a]
            if not (math.isfinite(lo) and math.isfinite(hi)):  # no bound on the torque
                raise ParameterError("model", "a motor's ctrlrange (its torque limit) must be "
                                     f"finite, is {lo:g} {hi:g}", m.actuator(a).name)
            if not (lo < 0.0 < hi) or abs(lo + hi) > 1e-9 * hi:
                raise ParameterError("model", "ctrlrange must be symmetric about 0",
                                     m.actuator(a).name)
            if hi < sys.float_info.min:  # 0 in the control cycle (odv.fpmode)
                raise ParameterError("model", "a motor's ctrlrange (its torque limit) must be "
                                     f"a normal number, is {lo:g} {hi:g}", m.actuator(a).name)
            lim[i] = hi
        return lim

    # ------------------------------------------------------------------ the held object
    def set_object_inertial(self, body: str, mass: float, p_EB_E: ArrayLike,
                            I_B_E: ArrayLike) -> None:
        """Give ``body`` (welded at E) the held object's nominal mass (kg), centre of gravity
        B from E in E (m) and inertia about B in E's axes (kg m^2, 3x3)."""
        m = self.model
        try:
            b = m.body(body).id
        except KeyError:
            raise ParameterError("object_body", "no such body", body) from None
        if m.body_jntnum[b] != 0:
            raise ParameterError("object_body", "must be welded (no joint)", body)
        R_WE = _body_to_site(m, b, self.site_id)
        p_b = R_WE[1] + R_WE[0] @ np.asarray(p_EB_E, dtype=float)  # B in the body's frame
        I_b = R_WE[0] @ np.asarray(I_B_E, dtype=float) @ R_WE[0].T
        w, V = np.linalg.eigh(I_b)
        if np.linalg.det(V) < 0:
            V[:, 0] *= -1.0
        quat = np.empty(4)
        mujoco.mju_mat2Quat(quat, V.ravel())
        m.body_mass[b] = mass
        m.body_ipos[b] = p_b
        m.body_iquat[b] = quat
        m.body_inertia[b] = w
        # a placeholder inertial at the body's origin lets MuJoCo skip body_ipos/iquat
        m.body_sameframe[b] = mujoco.mjtSameFrame.mjSAMEFRAME_NONE

    # ------------------------------------------------------------------ evaluation
    def evaluate(self, q: ArrayLike, qd: ArrayLike | None = None) -> RobotState:
        """Kinematics and dynamics at E for joint positions q (rad) and rates qd (rad/s)."""
        n = self.n
        qa = float_array("q", q, (n,))
        qda = np.zeros(n) if qd is None else float_array("qd", qd, (n,))
        RK.robot_eval(self.RI, self.RW, writable(qa), 0, writable(qda), 0)
        W, o = self.RW, self.RI
        J = W[o[RK.I_J]:o[RK.I_J] + 6 * n].reshape(6, n).copy()
        return RobotState(
            p_OE=W[o[RK.I_POS]:o[RK.I_POS] + 3].copy(),
            R_OE=W[o[RK.I_R]:o[RK.I_R] + 9].reshape(3, 3).copy(),
            V_OE_O=W[o[RK.I_V]:o[RK.I_V] + 6].copy(),
            J_OE_O=J,
            Jdot_qd=W[o[RK.I_JDQ]:o[RK.I_JDQ] + 6].copy(),
            M=W[o[RK.I_M]:o[RK.I_M] + n * n].reshape(n, n).copy(),
            c=W[o[RK.I_C]:o[RK.I_C] + n].copy(),
        )

    def rendered_basis(self, q: ArrayLike, tol: float = 1e-9) -> Array:
        """An orthonormal basis (6 x r, columns) of the twists of E the robot can produce at
        q, in O: the range of J. A planar SCARA gives (v_x, v_y, w_z): eq. (27)'s mask."""
        J = self.evaluate(q).J_OE_O
        U, s, _ = np.linalg.svd(J)
        r = int((s > tol * max(1.0, s[0])).sum())
        B = U[:, :r]
        # snap to the coordinate axes when the range is spanned by them (a planar robot)
        axes = np.flatnonzero(np.linalg.norm(B, axis=1) > 1.0 - 1e-9)
        if axes.size == r:
            B = np.eye(6)[:, axes]
        return B


#: what _load_mjcf compiled in this process, by file (path, modification time, size) and
#: options: a sweep or odv reproduce builds the same few models hundreds of times
_COMPILED: dict[tuple[str, int, int, bool, str], _Loaded] = {}


class _Loaded(NamedTuple):
    model: mujoco.MjModel
    site: str  #: the sensor's site: ``site``, or E at the flange (site or body) of that name
    joints: tuple[str, ...] | None  #: the flange's chain (odv.robot.mjcf), or None


def _load_mjcf(path: str, geometry: bool, site: str) -> _Loaded:
    """:func:`_compile_mjcf`'s model, a copy of the one compiled before in this process when
    the file has not changed since (an MJCF's included files are not checked)."""
    st = os.stat(path)
    key = (path, st.st_mtime_ns, st.st_size, geometry, site)
    hit = _COMPILED.get(key)
    if hit is None:
        hit = _COMPILED[key] = _compile_mjcf(path, geometry, site)
    return hit._replace(model=copy.copy(hit.model))  # its own: set_object_inertial writes it


def _arm_spec(path: str, site: str) -> tuple[mujoco.MjSpec, str, tuple[str, ...] | None]:
    """The file's spec. A file without odv's body ``object``, with a site or a body named
    ``site``: that is the flange and odv's conventions are added (odv.robot.mjcf); then the
    site is E and the joints are the flange's chain. A body of odv's own kind of file names
    no sensor (adapt_arm says so)."""
    spec = mujoco.MjSpec.from_file(path)
    if spec.site(site) is None and spec.body(site) is not None:
        return spec, "E", adapt_arm(spec, site, path)
    if spec.site(site) is not None and spec.body("object") is None:
        return spec, "E", adapt_arm(spec, site, path)
    floating = next((b.name for b in spec.bodies if b.gravcomp != 0.0), None)
    if floating is not None:  # the controller's model (MuJoCo's bias forces) has the weight
        raise ParameterError("model", f"body {floating!r} has gravcomp: MuJoCo would carry its "
                             "weight in the plant, which odv's controller compensates itself "
                             "(remove gravcomp)", path)
    return spec, site, None


def _compile_mjcf(path: str, geometry: bool, site: str) -> _Loaded:
    """The MJCF compiled, with its geoms, or without them (and without the contact pairs and
    sensors that may name them) when no body's inertial comes from its geoms, and then also
    without the sites other than ``site`` and the mocap bodies (fixed in the world, not part
    of the arm: the SCARA's wall) that carry neither a body nor ``site``: mj_kinematics
    places each of them at every evaluation, and the robot model's M, c, J and E's pose are
    the same to the bit without them."""
    named = site  # as the caller named it: the flange of a file odv adapts
    spec, site, joints = _arm_spec(path, named)
    mode = spec.compiler.inertiafromgeom
    from_geoms = mode == mujoco.mjtInertiaFromGeom.mjINERTIAFROMGEOM_TRUE or (
        mode == mujoco.mjtInertiaFromGeom.mjINERTIAFROMGEOM_AUTO
        and any(b.geoms and not b.explicitinertial for b in spec.bodies[1:]))
    if geometry or from_geoms:
        return _Loaded(spec.compile(), site, joints)
    sites = [s for s in spec.sites if s.name != site]
    mocap = [b for b in spec.bodies[1:]
             if b.mocap and not b.bodies and all(s.name != site for s in b.sites)]
    for element in [*spec.geoms, *spec.pairs, *spec.sensors, *sites, *mocap]:
        spec.delete(element)
    try:
        return _Loaded(spec.compile(), site, joints)
    except ValueError:  # something else names a geom or a site (a tendon's wrap, a site
        return _Loaded(_arm_spec(path, named)[0].compile(), site, joints)  # actuator): all


def _joint_acted_on(m: mujoco.MjModel, a: int, controlled: set[int]) -> int:
    """A controlled joint actuator ``a`` applies a force to (-1: none): through the joint, a
    tendon with the joint in it, or a tendon, site or slider-crank transmission between
    bodies that joint moves apart (a force at a single site pushes on every joint above
    it). An adhesion (body) transmission, which acts through contacts, is not looked at."""
    trn, obj, ref = (int(m.actuator_trntype[a]), int(m.actuator_trnid[a, 0]),
                     int(m.actuator_trnid[a, 1]))
    T = mujoco.mjtTrn
    if trn in (int(T.mjTRN_JOINT), int(T.mjTRN_JOINTINPARENT)):
        return obj if obj in controlled else -1
    bodies: list[int] = []
    if trn == int(T.mjTRN_TENDON):
        adr = int(m.tendon_adr[obj])
        for w in range(adr, adr + int(m.tendon_num[obj])):
            kind, o = int(m.wrap_type[w]), int(m.wrap_objid[w])
            if kind == int(mujoco.mjtWrap.mjWRAP_JOINT):
                if o in controlled:
                    return o
            elif kind == int(mujoco.mjtWrap.mjWRAP_SITE):
                bodies.append(int(m.site_bodyid[o]))
            elif kind in (int(mujoco.mjtWrap.mjWRAP_SPHERE), int(mujoco.mjtWrap.mjWRAP_CYLINDER)):
                bodies.append(int(m.geom_bodyid[o]))
    elif trn in (int(T.mjTRN_SITE), int(T.mjTRN_SLIDERCRANK)):
        bodies = [int(m.site_bodyid[obj]), int(m.site_bodyid[ref]) if ref >= 0 else 0]
    above = [_joints_above(m, b) & controlled for b in bodies]
    apart = above[0].union(*above) - above[0].intersection(*above) if above else set()
    return min(apart) if apart else -1


def _joints_above(m: mujoco.MjModel, body: int) -> set[int]:
    """The joints between the world and ``body`` (its own included)."""
    out: set[int] = set()
    while body > 0:
        adr = int(m.body_jntadr[body])
        out.update(range(adr, adr + int(m.body_jntnum[body])))
        body = int(m.body_parentid[body])
    return out


def _body_to_site(m: mujoco.MjModel, body: int, site: int) -> tuple[Array, Array]:
    """(R, p) of site E in ``body``'s frame (E's axes and origin in the body), from the model
    at qpos0 (the body is welded to E's body or is it)."""
    d = mujoco.MjData(m)
    mujoco.mj_kinematics(m, d)
    R_OB, p_OB = d.xmat[body].reshape(3, 3), d.xpos[body]
    R_OS, p_OS = d.site_xmat[site].reshape(3, 3), d.site_xpos[site]
    return R_OB.T @ R_OS, R_OB.T @ (p_OS - p_OB)
