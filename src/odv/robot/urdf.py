"""A URDF arm as odv's kind of model: MuJoCo reads the URDF, odv adds what a URDF cannot say.

A URDF gives the links' inertials, the joints, their ranges and effort limits; MuJoCo's parser
reads it (``MjSpec``). What odv's model files add by hand (docs/robots.md) is added here:

* the held object: a body ``object`` fixed to the flange link, its frame the flange's (= the
  sensor frame E), with the sites E, B, G, H at its origin and a placeholder inertial the
  simulator overwrites;
* the F/T sensor: MuJoCo ``force``/``torque`` sensors ``ft_force``/``ft_torque`` at site E;
* one ``motor`` per hinge or slide joint between the world and the flange (gear 1), its
  ``ctrlrange`` the joint's effort limit: those are the controlled joints, from the world
  out. A joint off that chain (a gripper's finger on the flange link, a mobile base's
  wheels) is fixed at its zero position: a URDF gives it no servo to hold it, and free it
  would swing on the arm, a force odv's controller does not model.

The links' visual and collision geometry is dropped before parsing (a URDF's meshes usually
live in a ROS package this machine does not have; odv's testbeds use no contacts), and fixed
joints are kept as bodies (MuJoCo would otherwise merge the flange link into its parent and
its frame would be lost). The flange is the link named by ``flange``, or by default the last
link of the chain (the link no joint leaves from, listed last in the file).
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import mujoco

from odv.errors import ParameterError
from odv.robot.mjcf import add_held_object

__all__ = ["load_urdf", "flange_link", "chain_joints"]


def flange_link(root: ET.Element) -> str:
    """The last link no joint leaves from."""
    parents = {j.find("parent").get("link") for j in root.iter("joint")  # type: ignore[union-attr]
               if j.find("parent") is not None}
    leaves = [link.get("name", "") for link in root.iter("link")
              if link.get("name") not in parents]
    if not leaves:
        raise ParameterError("model", "the URDF has no link a joint does not leave from")
    return leaves[-1]


def chain_joints(spec: mujoco.MjSpec, body: mujoco.MjsBody) -> tuple[str, ...]:
    """The joints between the world and ``body``, from the world out."""
    names: list[str] = []
    while body is not None and body != spec.worldbody:
        names = [j.name for j in body.joints] + names
        body = body.parent
    return tuple(names)


def load_urdf(path: str, flange: str | None = None) -> mujoco.MjModel:
    """The URDF at ``path`` as an MjModel with odv's conventions (module doc)."""
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as err:
        raise ParameterError("model", f"not a URDF (XML): {err}", path) from None
    if root.tag != "robot":
        raise ParameterError("model", "not a URDF (no <robot> element)", path)
    for link in root.iter("link"):
        for tag in ("visual", "collision"):
            for el in link.findall(tag):
                link.remove(el)
    mj = root.find("mujoco")
    if mj is None:
        mj = ET.SubElement(root, "mujoco")
    compiler = mj.find("compiler")
    if compiler is None:
        compiler = ET.SubElement(mj, "compiler")
    compiler.set("fusestatic", "false")
    compiler.set("discardvisual", "true")
    name = flange or flange_link(root)
    try:
        spec = mujoco.MjSpec.from_string(ET.tostring(root, encoding="unicode"))
    except ValueError as err:
        raise ParameterError("model", f"MuJoCo cannot read the URDF: {err}".splitlines()[0],
                             Path(path).name) from None
    body = spec.body(name)
    if body is None:
        raise ParameterError("site", "no such link in the URDF (the flange)", name)
    chain = chain_joints(spec, body)
    for joint in list(spec.joints):  # off the flange's chain: fixed (module doc)
        if joint.name not in chain:
            spec.delete(joint)
    add_held_object(spec, body)
    model = _compile(spec, path)
    for jname in chain:
        j = model.joint(jname).id
        kind = int(model.jnt_type[j])
        if kind not in (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE)):
            continue
        if not model.jnt_actfrclimited[j]:
            raise ParameterError("model", f"joint {jname} has no effort limit in the URDF", path)
        lo, hi = model.jnt_actfrcrange[j]
        spec.add_actuator(name=f"motor_{jname}", target=jname,
                          trntype=mujoco.mjtTrn.mjTRN_JOINT, ctrlrange=[lo, hi],
                          ctrllimited=mujoco.mjtLimited.mjLIMITED_TRUE)
    return _compile(spec, path)


def _compile(spec: mujoco.MjSpec, path: str) -> mujoco.MjModel:
    """MuJoCo's compile, its refusal in one line (the element it names included)."""
    try:
        return spec.compile()
    except ValueError as err:
        lines = [ln.strip() for ln in str(err).splitlines() if ln.strip()]
        what = lines[0].removeprefix("Error: ") if lines else "no reason given"
        where = f" ({lines[1]})" if len(lines) > 1 else ""
        hint = ("; every moving link needs an <inertial> (odv drops the links' meshes, so "
                "MuJoCo cannot compute one from them)" if "mass and inertia" in what else "")
        raise ParameterError("model", f"MuJoCo cannot compile the URDF: {what}{where}{hint}",
                             path) from None
