"""Any MJCF arm as odv's kind of model: name its flange, odv adds the rest.

The arms researchers have come as MJCF files written for MuJoCo (a robot maker's, MuJoCo
Menagerie's, a lab's own), driven by position servos, without a wrist sensor or a held
object. Where such a file (one without odv's body ``object``) has a site named as the
scenario's ``[robot] site`` (MuJoCo Menagerie's ``attachment_site`` on the flange), or a body
of that name, that is the flange: the sensor frame E is the site's frame, or the body's. odv
then adds what its own model files carry (docs/robots.md), as it does for a URDF
(odv.robot.urdf):

* one torque motor per hinge or slide joint between the world and the flange (gear 1,
  ``ctrlrange`` +-the joint's torque limit): an actuator that drove such a joint (through it,
  or jointinparent: the same on a hinge or slide; two are refused) becomes that motor; the
  limit is the joint's ``actuatorfrcrange``, else the actuator's ``forcerange`` times its
  gear (the smaller side, so that the range is symmetric), else, for an actuator that
  already is a torque motor, its ``ctrlrange`` times its gear; else the file is refused
  naming the joint. The keyframes' controls of those motors are set to zero (a position
  target is not a torque). Other actuators (a gripper's) are left as they are: they hold
  their targets;
* the held object: a body ``object`` fixed to the flange at E, its frame E, with the sites
  E, B, G, H and a placeholder inertial the simulator overwrites;
* the F/T sensor: MuJoCo ``force``/``torque`` sensors ``ft_force``/``ft_torque`` at site E.

MuJoCo's ``gravcomp`` (MuJoCo Menagerie's stand-in for a robot's own gravity compensation: a
force from nowhere that carries a body's weight) is removed from every body, as the servos
are: odv's controller compensates the arm's weight through its motors, within their limits,
as a real arm's motors do. Left in, the plant would float while the controller's model
(MuJoCo's bias forces, gravity included) lifted it.

The controlled joints are then the chain's, in order from the world to the flange.
"""

from __future__ import annotations

import math
import sys

import mujoco
import numpy as np

from odv.errors import ParameterError

__all__ = ["adapt_arm", "add_held_object"]

_ARM_JOINTS = (mujoco.mjtJoint.mjJNT_HINGE, mujoco.mjtJoint.mjJNT_SLIDE)
_JOINT_TRN = (mujoco.mjtTrn.mjTRN_JOINT, mujoco.mjtTrn.mjTRN_JOINTINPARENT)


def adapt_arm(spec: mujoco.MjSpec, flange: str, path: str) -> tuple[str, ...]:
    """Give ``spec`` odv's conventions with the site or body ``flange`` as the flange, E at
    its frame (module doc); returns the controlled joints' names, from the world to the
    flange."""
    site = spec.site(flange)
    body = site.parent if site is not None else spec.body(flange)
    if body is None:
        raise ParameterError("site", "no such site, nor a body of that name (the flange)",
                             flange)
    if body == spec.worldbody:
        raise ParameterError("site", "the world is not a flange", flange)
    if spec.body("object") is not None:  # odv's own kind of file: its sensor is a site
        raise ParameterError("site", "not a site of this model, which already holds odv's "
                             "object (body 'object'): name its sensor site (E)", flange)
    pos, quat = [0.0, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0]
    if site is not None:
        pos, quat = _site_pose(spec, site)
    chain: list[mujoco.MjsJoint] = []
    b = body
    while b is not None and b != spec.worldbody:
        if any(j.type not in _ARM_JOINTS for j in b.joints):
            raise ParameterError("site", "a free or ball joint lies between the world and the "
                                 f"flange (body {b.name}): not an arm", flange)
        chain = list(b.joints) + chain
        b = b.parent
    if not chain:
        raise ParameterError("site", "no hinge or slide joint between the world and the "
                             "flange", flange)
    names = tuple(j.name for j in chain)
    if not all(names) or len(set(names)) != len(names):
        raise ParameterError("model", "every joint to the flange needs a name of its own",
                             path)
    # on a hinge or slide, jointinparent is the joint's own transmission
    driving: dict[str, mujoco.MjsActuator] = {}
    for a in spec.actuators:
        if a.trntype in _JOINT_TRN and a.target in names:
            if a.target in driving:
                raise ParameterError("model", f"joint {a.target} is driven by two actuators "
                                     f"({driving[a.target].name}, {a.name}): a joint may have "
                                     "one motor only", path)
            driving[a.target] = a
    n_file = len(spec.actuators)  # the file's own, before odv adds any
    replaced = []
    for j in chain:
        limit = _torque_limit(j, driving.get(j.name))
        if limit is None:
            raise ParameterError("model", f"joint {j.name} has no torque limit (give it "
                                 "actuatorfrcrange, or its actuator a forcerange)", path)
        if not (math.isfinite(limit) and limit >= sys.float_info.min):  # no bound, or 0
            raise ParameterError("model", f"joint {j.name}'s torque limit must be finite and "
                                 "a normal number > 0 (its actuatorfrcrange, else its "
                                 "actuator's forcerange or ctrlrange times its gear, is "
                                 f"{limit:g})", path)
        act = driving.get(j.name) or spec.add_actuator(name=f"motor_{j.name}", target=j.name,
                                                       trntype=mujoco.mjtTrn.mjTRN_JOINT)
        _rotor_to_joint(act, j, path)
        act.set_to_motor()
        act.trntype = mujoco.mjtTrn.mjTRN_JOINT
        act.gear = [1.0, 0.0, 0.0, 0.0, 0.0, 0.0]
        act.ctrlrange = [-limit, limit]
        act.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
        act.forcelimited = mujoco.mjtLimited.mjLIMITED_FALSE
        act.dyntype = mujoco.mjtDyn.mjDYN_NONE
        replaced.append(act)
    order = list(spec.actuators)
    motors = [order.index(a) for a in replaced]
    for k, key in enumerate(spec.keys):  # a position target is not a torque
        ctrl = list(key.ctrl)
        if len(ctrl) > n_file:  # MuJoCo refuses it; padded for the added motors, it fit
            raise ParameterError("model", f"keyframe {key.name or k} has {len(ctrl)} controls; "
                                 f"the file has {n_file} actuators", path)
        if ctrl:
            ctrl += [0.0] * (len(order) - len(ctrl))
            for i in motors:
                ctrl[i] = 0.0
            key.ctrl = ctrl
    for b in spec.bodies:  # the motors carry the weight (module doc)
        b.gravcomp = 0.0
    add_held_object(spec, body, pos, quat)
    return names


def _rotor_to_joint(act: mujoco.MjsActuator, joint: mujoco.MjsJoint, path: str) -> None:
    """An actuator's own armature and damping (MuJoCo 4's, the motor's rotor and its
    back-EMF: gear^2 times them act on the joint) moved to the joint, where they stay when the
    actuator becomes a gear-1 motor and where odv's controller reads them (M, the damping it
    compensates). A delay of its force (``delay``) is refused: odv's controller would not
    know the plant's torque arrives late."""
    name = act.name or f"the actuator of {joint.name}"
    if getattr(act, "delay", 0.0) > 0.0:
        raise ParameterError("model", f"actuator {name} delays its force by {act.delay:g} s, "
                             "a delay odv's controller does not model (remove it)", path)
    g2 = float(act.gear[0]) ** 2
    damping = getattr(act, "damping", None)
    if damping is not None and any(damping):
        if any(damping[1:]):
            raise ParameterError("model", f"actuator {name} has a nonlinear damping, which "
                                 "odv's controller does not model (keep its linear term)",
                                 path)
        if np.ndim(joint.damping):  # MuJoCo 4: [linear, polynomial terms]
            jd = list(joint.damping)
            jd[0] += g2 * float(damping[0])
            joint.damping = jd
        else:
            joint.damping = joint.damping + g2 * float(damping[0])
        act.damping = [0.0] * len(damping)
    if getattr(act, "armature", 0.0):
        joint.armature = joint.armature + g2 * act.armature
        act.armature = 0.0


def _site_pose(spec: mujoco.MjSpec, site: mujoco.MjsSite) -> tuple[list[float], list[float]]:
    """The site's position and unit quaternion in its body: as written when given so (a
    position and a quaternion, no <frame>), else as MuJoCo compiles them (Euler angles, an
    axis-angle, a frame around it, a ``fromto``, which MuJoCo takes over pos and quat),
    which compiles the whole file once more."""
    if (site.frame is None and site.alt.type == mujoco.mjtOrientation.mjORIENTATION_QUAT
            and math.isnan(site.fromto[0])):
        q = [float(v) for v in site.quat]
        norm = math.sqrt(sum(v * v for v in q))
        if norm > 0.0:
            return [float(v) for v in site.pos], [v / norm for v in q]
    m = spec.compile()
    return m.site(site.name).pos.tolist(), m.site(site.name).quat.tolist()


def add_held_object(spec: mujoco.MjSpec, flange: mujoco.MjsBody,
                    pos: list[float] | None = None, quat: list[float] | None = None) -> None:
    """The body ``object`` fixed to ``flange`` at ``pos``, ``quat`` in it (default: its
    origin and axes; the object's frame is E) with the sites E, B, G, H and a placeholder
    inertial the simulator overwrites, and the F/T sensors ``ft_force``/``ft_torque`` at E
    (as odv's own model files have them: docs/robots.md)."""
    obj = flange.add_body(name="object", pos=pos or [0.0, 0.0, 0.0],
                          quat=quat or [1.0, 0.0, 0.0, 0.0])
    obj.mass, obj.inertia, obj.explicitinertial = 0.001, [1e-6, 1e-6, 1e-6], True
    for site in ("E", "B", "G", "H"):
        s = obj.add_site(name=site, pos=[0.0, 0.0, 0.0], quat=[1.0, 0.0, 0.0, 0.0])
        # the object's own frame, not a default class's orientation or fromto (the flange's
        # childclass, the file's <default><site euler=...>) turned or moved from it
        s.alt.type = mujoco.mjtOrientation.mjORIENTATION_QUAT
        s.fromto = [math.nan, 0.0, 0.0, 0.0, 0.0, 0.0]
    for sensor, kind in (("ft_force", mujoco.mjtSensor.mjSENS_FORCE),
                         ("ft_torque", mujoco.mjtSensor.mjSENS_TORQUE)):
        spec.add_sensor(name=sensor, type=kind, objtype=mujoco.mjtObj.mjOBJ_SITE, objname="E")


def _torque_limit(joint: mujoco.MjsJoint, actuator: mujoco.MjsActuator | None
                  ) -> float | None:
    """The joint's torque limit (N m or N) from the file, or None."""
    lo, hi = joint.actfrcrange
    if joint.actfrclimited != mujoco.mjtLimited.mjLIMITED_FALSE and lo < 0.0 < hi:
        return float(min(-lo, hi))
    if actuator is None:
        return None
    # the joint's torque is gear x the actuator's force (Python floats: an overflow is
    # inf, refused by the caller, without numpy's warning)
    gear = abs(float(actuator.gear[0]))
    if actuator.forcelimited != mujoco.mjtLimited.mjLIMITED_FALSE:
        lo, hi = actuator.forcerange
        if lo < 0.0 < hi and gear > 0.0:
            return float(min(-lo, hi)) * gear
    motor = (actuator.gaintype == mujoco.mjtGain.mjGAIN_FIXED
             and actuator.biastype == mujoco.mjtBias.mjBIAS_NONE
             and actuator.dyntype == mujoco.mjtDyn.mjDYN_NONE and actuator.gainprm[0] == 1.0)
    if motor and actuator.ctrllimited != mujoco.mjtLimited.mjLIMITED_FALSE:
        lo, hi = actuator.ctrlrange  # a torque motor already: its control is its force
        if lo < 0.0 < hi and gear > 0.0:
            return float(min(-lo, hi)) * gear
    return None
