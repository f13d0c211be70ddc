"""A run as a Rerun recording (``.rrd``): the 3-D scene and every logged signal on one timeline.

Written after the run from its log (the 1 kHz loop pays nothing), with ``rerun-sdk``
(``pip install odv[viewer]``); open it with ``rerun FILE.rrd``. docs/viewer.md says why
Rerun and lists the entities:

* ``world/robot/<geom>``, ``world/object/<geom>``: the MuJoCo model's geoms at the logged
  joint positions; ``world/virtual_object``: the ghost (odv.experiments.scene);
  ``world/hand``: the operator's grip point H;
* ``world/frames/{O,E,B,G,H,C}``: the frames, with their axes (X red, Y green, Z blue);
* ``world/wrench/<point>_<true|hat>/{force,moment}``: arrows in O at B, G and H
  (0.01 m per N, 0.1 m per N m);
* ``signals/<column>``: every column of log.csv, named with its unit.

The timeline is ``time`` (the simulated time, s).
"""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np

from odv.config import write_atomic
from odv.experiments import scene as S
from odv.experiments.runner import RunResult

TIMELINE = "time"
_WRENCH_RGB = {"B_true": (40, 40, 40), "B_hat": (31, 119, 180), "G_hat": (148, 103, 189),
               "H_true": (200, 30, 30), "H_hat": (255, 127, 14)}


def _rerun():
    try:
        import rerun as rr
    except ImportError:  # an optional part
        from odv.errors import ParameterError

        raise ParameterError("--log-viewer", "needs rerun-sdk: pip install 'odv[viewer]'",
                             "rerun-sdk missing") from None
    return rr


def _quat_xyzw(R: np.ndarray) -> np.ndarray:
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(R, dtype=float).ravel())
    return np.array([q[1], q[2], q[3], q[0]])  # MuJoCo's w, x, y, z -> Rerun's x, y, z, w


def _shape(rr, model: mujoco.MjModel, g: int):
    """The Rerun archetype of geom g, in the geom's frame (None for a type not drawn)."""
    T, size = model.geom_type[g], model.geom_size[g]
    color = [(np.asarray(model.geom_rgba[g]) * 255).astype(np.uint8)]
    G = mujoco.mjtGeom
    if T == G.mjGEOM_CAPSULE:  # Rerun's capsule runs from 0 to +length along Z
        return rr.Capsules3D(lengths=[2 * size[1]], radii=[size[0]],
                             translations=[[0, 0, -size[1]]], colors=color)
    if T == G.mjGEOM_CYLINDER:
        return rr.Cylinders3D(lengths=[2 * size[1]], radii=[size[0]], colors=color)
    if T == G.mjGEOM_BOX:
        return rr.Boxes3D(half_sizes=[size], colors=color, fill_mode="solid")
    if T == G.mjGEOM_SPHERE:
        return rr.Ellipsoids3D(half_sizes=[[size[0]] * 3], colors=color, fill_mode="solid")
    if T == G.mjGEOM_ELLIPSOID:
        return rr.Ellipsoids3D(half_sizes=[size], colors=color, fill_mode="solid")
    if T == G.mjGEOM_MESH:
        mid = model.geom_dataid[g]
        v0, nv = model.mesh_vertadr[mid], model.mesh_vertnum[mid]
        f0, nf = model.mesh_faceadr[mid], model.mesh_facenum[mid]
        return rr.Mesh3D(vertex_positions=model.mesh_vert[v0:v0 + nv],
                         triangle_indices=model.mesh_face[f0:f0 + nf], albedo_factor=color[0])
    return None


def _pose_columns(rr, R: np.ndarray, p: np.ndarray):
    return rr.Transform3D.columns(translation=p, quaternion=np.array([_quat_xyzw(r) for r in R]))


def recording_bytes(result: RunResult, every: int = 1) -> bytes:
    """The run as the bytes of an ``.rrd`` file (scene every ``every``-th logged sample,
    signals at every sample)."""
    rr = _rerun()
    log = result.log
    if log.n < 1:
        raise ValueError("the run logged no sample")
    rec = rr.RecordingStream("odv", recording_id=f"odv-{result.scenario.name}")
    mem = rec.memory_recording()
    replay = S.SceneReplay(result)
    rows = np.arange(0, log.n, every)
    t_scene = rr.TimeColumn(TIMELINE, duration=log["t"][rows])
    frames = [replay.frame(int(k)) for k in rows]

    rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    rec.log("world/frames/O", rr.TransformAxes3D(0.15), static=True)
    m = replay.model
    for g, name, part in replay.geoms:
        shape = _shape(rr, m, g)
        if shape is None:
            continue
        path = f"world/{part}/{rr.escape_entity_path_part(name)}"
        rec.log(path, shape, static=True)
        if part == "world":
            rec.log(path, rr.Transform3D(translation=frames[0].geom_p[g],
                                         quaternion=_quat_xyzw(frames[0].geom_R[g])),
                    static=True)
            continue
        R = np.array([f.geom_R[g] for f in frames])
        p = np.array([f.geom_p[g] for f in frames])
        rec.send_columns(path, indexes=[t_scene], columns=_pose_columns(rr, R, p))
    ghost = "world/virtual_object"
    rec.log(ghost, rr.Ellipsoids3D(half_sizes=[replay.half_sizes],
                                   colors=[np.array(S.GHOST_RGBA) * 255],
                                   fill_mode="solid", labels=["virtual object"]), static=True)
    rec.send_columns(ghost, indexes=[t_scene], columns=_pose_columns(
        rr, np.array([f.ghost[0] for f in frames]), np.array([f.ghost[1] for f in frames])))
    rec.log("world/hand", rr.Ellipsoids3D(half_sizes=[[0.015] * 3],
                                          colors=[np.array(S.HAND_RGBA) * 255],
                                          labels=["operator's hand (H)"]), static=True)
    rec.send_columns("world/hand", indexes=[t_scene], columns=rr.Transform3D.columns(
        translation=np.array([replay.hand(int(k)) for k in rows])))
    for name in (*S.FRAMES, "C"):
        path = f"world/frames/{name}"
        rec.log(path, rr.TransformAxes3D(0.06), static=True)
        rec.send_columns(path, indexes=[t_scene], columns=_pose_columns(
            rr, np.array([f.site[name][0] for f in frames]),
            np.array([f.site[name][1] for f in frames])))
    for key, point in S.WRENCH_POINT.items():
        origin = np.array([f.site[point][1] for f in frames])
        w = np.array([f.wrench[key] for f in frames])
        for part, cols, scale in (("force", slice(0, 3), S.FORCE_SCALE),
                                  ("moment", slice(3, 6), S.MOMENT_SCALE)):
            path = f"world/wrench/{key}/{part}"
            rec.log(path, rr.Arrows3D(vectors=[[0, 0, 0]], colors=[_WRENCH_RGB[key]]),
                    static=True)
            rec.send_columns(path, indexes=[t_scene], columns=rr.Arrows3D.columns(
                vectors=w[:, cols] * scale, origins=origin))
    t_all = rr.TimeColumn(TIMELINE, duration=log["t"])
    for name, unit, _ in log.columns:
        if name == "t":
            continue
        path = f"signals/{name}"
        rec.log(path, rr.SeriesLines(names=[f"{name} [{unit}]"]), static=True)
        rec.send_columns(path, indexes=[t_all], columns=rr.Scalars.columns(scalars=log[name]))
    rec.log("signals", rr.TextDocument(_units_markdown(log.columns), media_type="text/markdown"),
            static=True)
    rec.flush()
    return bytes(mem.drain_as_bytes())


def _units_markdown(columns) -> str:
    rows = ["| signal | unit | meaning |", "|---|---|---|"]
    rows += [f"| {n} | {u} | {m} |" for n, u, m in columns]
    return "\n".join(rows)


def write_recording(path: str | Path, result: RunResult, every: int = 1) -> Path:
    """Write the run's ``.rrd`` to ``path`` (atomically)."""
    p = Path(path)
    write_atomic(p, recording_bytes(result, every))
    return p
