"""The 3-D scene of a run, replayed from its log: what the viewer log, the videos and
``odv view`` draw.

The robot and the real object are the MuJoCo model's own geoms, placed by MuJoCo's forward
kinematics at the logged joint positions (the plant's model, with the scenario's object
and frame layout, :func:`odv.experiments.runner.make_plant`). The virtual object is drawn
as a ghost: the uniform ellipsoid with the virtual mass and inertia tensor about G (a disc
for E2's disc), at the virtual model's G, turned as the reference the controller follows
(the logged reference orientation of E, times G's orientation in E).

Wrench arrows: forces in N drawn at ``FORCE_SCALE`` m per N, moments in N m at
``MOMENT_SCALE`` m per N m, all in O's axes.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from odv.experiments.runner import RunResult, make_plant
from odv.experiments.scenario import Scenario

FORCE_SCALE = 0.01  #: m of arrow per N
MOMENT_SCALE = 0.1  #: m of arrow per N m
FRAMES = ("E", "B", "G", "H")  #: the object's frames (sites of the model); O and C besides
GHOST_RGBA = (0.55, 0.25, 0.85, 0.35)  #: the virtual object: translucent purple
HAND_RGBA = (0.9, 0.1, 0.1, 1.0)


def ghost_half_sizes(scenario: Scenario, thickness: float = 0.004) -> np.ndarray:
    """Semi-axes (m) of the uniform ellipsoid with the virtual object's mass and inertia about
    G in G's axes: I_x = m (b^2 + c^2) / 5 and so on; a semi-axis that comes out (nearly)
    zero, as for a flat disc, is drawn ``thickness`` thick."""
    vo = scenario.virtual_object
    inertia = np.asarray(vo.inertia_G, dtype=float)
    d = np.diag(inertia) if inertia.ndim == 2 else inertia
    sq = 2.5 / vo.mass * (d.sum() - 2.0 * d)  # a_i^2 = 5 / (2 m) (I_j + I_k - I_i)
    return np.sqrt(np.maximum(sq, thickness**2))


@dataclass
class Frame:
    """Everything drawn at one logged sample: poses (R, p) in O of the model's geoms, the
    sites E, B, G, H, the compliance centre C and the virtual object's G; H's position;
    the wrenches in O at B (true and estimated), at G (the estimate that drives the virtual
    model) and at H (true and estimated)."""

    t: float
    geom_R: np.ndarray  # (ngeom, 3, 3)
    geom_p: np.ndarray  # (ngeom, 3)
    site: dict[str, tuple[np.ndarray, np.ndarray]]
    ghost: tuple[np.ndarray, np.ndarray]
    wrench: dict[str, np.ndarray]  # name -> [f; n] in O


class SceneReplay:
    """The scene of a run at any logged sample: :meth:`frame` (k) runs MuJoCo's kinematics at
    the logged joint positions of row k. ``geoms``: the drawn geoms (the model's visible ones
    but the floor plane), each (id, name, part) with part ``robot`` or ``object``."""

    def __init__(self, result: RunResult) -> None:
        self.result = result
        self.scenario = sc = result.scenario
        self.plant = plant = make_plant(sc)
        self.model, self.data = plant.model, plant.data
        m = self.model
        obj = plant._body_obj
        self.geoms = []
        for g in range(m.ngeom):
            if m.geom_type[g] == mujoco.mjtGeom.mjGEOM_PLANE or m.geom_rgba[g, 3] < 0.5:
                continue  # the floor, the (disabled) wall
            if m.geom_bodyid[g] == 0:
                part = "world"
            else:
                part = "object" if m.geom_bodyid[g] == obj else "robot"
            self.geoms.append((g, m.geom(g).name or f"geom{g}", part))
        self.half_sizes = ghost_half_sizes(sc)
        log = result.log
        self.q = log.joints("q")
        self.n = log.n
        # the start: orientation of G and the compliance centre C (= G at the reset)
        self._set(0)
        self.R_OG0, self.p_OC = plant.site_pose("G")
        self.R_EG = np.asarray(sc.object.R_EG)

    def _set(self, k: int) -> None:
        d = self.data
        d.qpos[self.plant._qadr] = self.q[k]
        mujoco.mj_kinematics(self.model, d)

    def frame(self, k: int) -> Frame:
        log, d = self.result.log, self.data
        self._set(k)
        site = {name: self.plant.site_pose(name) for name in FRAMES}
        q = np.array([log[f"q{c}_E_ref"][k] for c in "wxyz"])
        R_OE_ref = np.zeros(9)
        mujoco.mju_quat2Mat(R_OE_ref, q / np.linalg.norm(q))
        R_ref = R_OE_ref.reshape(3, 3) @ self.R_EG
        p_G = np.array([log["x_G_vim"][k], log["y_G_vim"][k], log["z_G_vim"][k]])
        site["C"] = (self.R_OG0, self.p_OC)
        R_OB, p_OB = site["B"]
        R_OH, p_OH = site["H"]

        def at(prefix: str, R: np.ndarray) -> np.ndarray:
            w = np.array([log[f"{prefix}_{c}"][k] for c in ("fx", "fy", "fz", "nx", "ny", "nz")])
            return np.concatenate([R @ w[:3], R @ w[3:]])

        hat_B = at("F_Ba_B_hat", R_OB)
        # the same estimate moved to G, the point the virtual model is driven at
        hat_G = hat_B.copy()
        hat_G[3:] += np.cross(p_OB - site["G"][1], hat_B[:3])
        wrench = {"B_true": at("F_Ba_B_true", R_OB), "B_hat": hat_B, "G_hat": hat_G,
                  "H_true": at("F_a_H_true", R_OH), "H_hat": at("F_a_H_hat", R_OH)}
        return Frame(float(log["t"][k]), d.geom_xmat.reshape(-1, 3, 3).copy(),
                     d.geom_xpos.copy(), site, (R_ref, p_G), wrench)

    def hand(self, k: int) -> np.ndarray:
        log = self.result.log
        return np.array([log["x_H"][k], log["y_H"][k], log["z_H"][k]])


#: where each wrench arrow starts: the site it acts at
WRENCH_POINT = {"B_true": "B", "B_hat": "B", "G_hat": "G", "H_true": "H", "H_hat": "H"}


# ---------------------------------------------------------------- MuJoCo's scene (videos, odv view)
def _add_geom(scn: mujoco.MjvScene) -> mujoco.MjvGeom | None:
    if scn.ngeom >= scn.maxgeom:
        return None
    g = scn.geoms[scn.ngeom]
    scn.ngeom += 1
    return g


def add_ghost(scn: mujoco.MjvScene, R: np.ndarray, p: np.ndarray,
              half_sizes: np.ndarray) -> None:
    """The virtual object's ellipsoid at (R, p) into a MuJoCo scene (visual only)."""
    g = _add_geom(scn)
    if g is not None:
        mujoco.mjv_initGeom(g, mujoco.mjtGeom.mjGEOM_ELLIPSOID, np.asarray(half_sizes, float),
                            np.asarray(p, float), np.asarray(R, float).ravel(),
                            np.array(GHOST_RGBA, dtype=np.float32))


def add_arrow(scn: mujoco.MjvScene, origin: np.ndarray, vector: np.ndarray,
              rgba: tuple[float, float, float, float], width: float = 0.006) -> None:
    """An arrow from ``origin`` along ``vector`` (m) into a MuJoCo scene; none if shorter
    than 2 mm."""
    if float(np.linalg.norm(vector)) < 2e-3:
        return
    g = _add_geom(scn)
    if g is not None:
        mujoco.mjv_initGeom(g, mujoco.mjtGeom.mjGEOM_ARROW, np.zeros(3), np.zeros(3),
                            np.eye(3).ravel(), np.array(rgba, dtype=np.float32))
        mujoco.mjv_connector(g, mujoco.mjtGeom.mjGEOM_ARROW, width, np.asarray(origin, float),
                             np.asarray(origin, float) + np.asarray(vector, float))


def add_sphere(scn: mujoco.MjvScene, p: np.ndarray, radius: float,
               rgba: tuple[float, float, float, float]) -> None:
    g = _add_geom(scn)
    if g is not None:
        mujoco.mjv_initGeom(g, mujoco.mjtGeom.mjGEOM_SPHERE, np.full(3, radius),
                            np.asarray(p, float), np.eye(3).ravel(),
                            np.array(rgba, dtype=np.float32))


#: wrench arrows drawn in MuJoCo's scene: the true hand force at H and its estimate
ARROWS_RGBA = {"H_true": (0.8, 0.1, 0.1, 1.0), "H_hat": (1.0, 0.55, 0.05, 1.0)}


def decorate(scn: mujoco.MjvScene, ghost: tuple[np.ndarray, np.ndarray],
             half_sizes: np.ndarray, p_OH: np.ndarray, F_true_O: np.ndarray,
             F_hat_O: np.ndarray) -> None:
    """What odv adds to MuJoCo's picture of the plant: the ghost of the virtual object, the
    operator's hand at H and the hand's force (true, red; estimated, orange; 0.01 m per N)."""
    add_ghost(scn, ghost[0], ghost[1], half_sizes)
    add_sphere(scn, p_OH, 0.015, HAND_RGBA)
    add_arrow(scn, p_OH, FORCE_SCALE * np.asarray(F_true_O)[:3], ARROWS_RGBA["H_true"])
    add_arrow(scn, p_OH, FORCE_SCALE * np.asarray(F_hat_O)[:3], ARROWS_RGBA["H_hat"], 0.004)


def camera_for(points: np.ndarray) -> mujoco.MjvCamera:
    """A free camera looking down at 65 degrees on the box around ``points`` (m, in O) and the
    robot's base at O."""
    pts = np.vstack([np.zeros(3), np.asarray(points, float).reshape(-1, 3)])
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_FREE
    cam.lookat[:] = 0.5 * (lo + hi)
    cam.distance = 1.6 * float(np.max(hi - lo)) + 0.6
    cam.elevation = -65.0
    cam.azimuth = 110.0
    return cam
