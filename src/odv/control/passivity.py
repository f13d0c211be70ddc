"""A passivity observer and controller at the operator's hand port (after Hannaford and Ryu).

The rendered object is passive when the energy the operator has put in through the hand,
E_obs(t) = integral of F_a . V dt, never falls below zero (the run starts at rest): a passive
object can only give back energy it stored. odv observes that energy every control period
*without* the Q-filtered estimate (a limit cycle far above Q's bandwidth would be invisible
through it): by the energy balance of the held object on the nominal model the observer
already uses (mass m, inertia ^B I_B, its weight),

    E_obs(k) = E_obs(k-1) + [T(V_k) - T(V_{k-1})] - dt (^B F_Bm . V_k - m g_B . v_k),

with T the object's kinetic energy from the encoders' twist V = [v_B; w_B] of B (in B) and
^B F_Bm the raw F/T wrench moved to B (eq. 14): what the robot put in through the sensor,
subtracted from what the object gained.

When E_obs falls below ``-energy_margin`` (sensor bias and noise make a small margin
necessary), the passivity controller adds damping to the virtual model, a force
-alpha [v_G; rho^2 w_G] on its twist at G, with alpha (N s/m) chosen to dissipate the deficit
within the period and capped at ``max_damping``; the dissipated energy is credited to E_obs
(the standard PO/PC bookkeeping). rho is the virtual object's radius of gyration, which puts
translation and rotation on one energy scale. The controller is meant for
short non-passive episodes; a sustained one means energy comes from a loop the virtual
model's damping cannot settle (a structural mode, delay in the torque path). The observer
latches a safe stop ``stop_after`` seconds into an episode (which starts when the controller
first acts) if the controller still acted in the episode's second half, or at once when the
deficit left after it exceeds ``stop_energy`` (it is saturated). The control cycle then holds
with its safe output and a simulated run ends, reported.

Why PO/PC and not an energy tank: the PO needs no model of the rendered object's stored
energy (a tank must be sized to it), adds nothing while the port is passive (the rendering is
unchanged in stable runs), and its one state, E_obs, is directly the quantity to check.

Arrays: the parameters at ``P[p:p + PO_P_SIZE]`` and the state at ``S[s:s + PO_S_SIZE]`` of
the host block (the control cycle's own arrays).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from odv import validation as val
from odv.estimation import kernel as OK

# parameters
PO_P_ON, PO_P_MARGIN, PO_P_ALPHA_MAX, PO_P_STOP, PO_P_RHO2, PO_P_DT, PO_P_AFTER = range(7)
PO_P_SIZE = 7
# state
(PO_S_E, PO_S_T_PREV, PO_S_ALPHA, PO_S_DISSIPATED, PO_S_DETECT_T, PO_S_STOP, PO_S_TIME,
 PO_S_STARTED, PO_S_EPISODE_T, PO_S_LAST_ACT_T) = range(10)
PO_S_SIZE = 10


@dataclass(frozen=True)
class PassivityParams:
    """``[passivity]``: off by default (the paper has none). ``energy_margin`` (J): the
    deficit tolerated before the controller acts; ``max_damping`` (N s/m): its cap;
    ``stop_energy`` (J): the deficit left after it that latches a safe stop at once;
    ``stop_after`` (s): how long an episode of the controller acting may last before the
    safe stop."""

    enabled: bool = False
    energy_margin: float = 0.05
    max_damping: float = 2000.0
    stop_energy: float = 0.5
    stop_after: float = 0.04

    def __post_init__(self) -> None:
        s = object.__setattr__
        if not isinstance(self.enabled, bool):
            from odv.errors import ParameterError

            raise ParameterError("enabled", "must be true or false", self.enabled)
        s(self, "energy_margin", val.nonnegative("energy_margin", self.energy_margin, "J"))
        s(self, "max_damping", val.positive("max_damping", self.max_damping, "N s/m"))
        s(self, "stop_energy", val.positive("stop_energy", self.stop_energy, "J"))
        s(self, "stop_after", val.positive("stop_after", self.stop_after, "s"))

    def pack(self, rho2: float, dt: float) -> np.ndarray:
        """The kernel's parameters, with the virtual object's rho^2 (m^2) and the period."""
        P = np.zeros(PO_P_SIZE)
        P[PO_P_ON] = float(self.enabled)
        P[PO_P_MARGIN], P[PO_P_ALPHA_MAX] = self.energy_margin, self.max_damping
        P[PO_P_STOP], P[PO_P_RHO2], P[PO_P_DT] = self.stop_energy, rho2, dt
        P[PO_P_AFTER] = self.stop_after
        return P


@njit(cache=True, inline="always")
def _kinetic(Po, So):
    """The held object's kinetic energy from the encoders' twist of B (nominal model)."""
    u = OK.S_U
    v0, v1, v2 = So[u], So[u + 1], So[u + 2]
    w0, w1, w2 = So[u + 3], So[u + 4], So[u + 5]
    I = OK.P_I
    Iw0 = Po[I] * w0 + Po[I + 1] * w1 + Po[I + 2] * w2
    Iw1 = Po[I + 3] * w0 + Po[I + 4] * w1 + Po[I + 5] * w2
    Iw2 = Po[I + 6] * w0 + Po[I + 7] * w1 + Po[I + 8] * w2
    return 0.5 * (Po[OK.P_M] * (v0 * v0 + v1 * v1 + v2 * v2) + w0 * Iw0 + w1 * Iw1 + w2 * Iw2)


@njit(cache=True)
def po_step(P, p, S, s, Po, So, Sv, vy, F, f):
    """One period: the port's energy from the observer's arrays (Po, So: the nominal object,
    the encoders' twist, the raw sensor wrench at B), then the damping on the virtual model's
    twist (Sv[vy + 7:vy + 13], [v; w] at G in G) subtracted from its input F[f:f + 6]."""
    if P[p + PO_P_ON] == 0.0:
        return
    dt = P[p + PO_P_DT]
    S[s + PO_S_TIME] += dt
    T = _kinetic(Po, So)
    if S[s + PO_S_STARTED] == 0.0:  # the first period: the reference of the kinetic energy
        S[s + PO_S_T_PREV] = T
        S[s + PO_S_STARTED] = 1.0
    u, fb, rob = OK.S_U, OK.S_FBM, OK.S_R_OB
    pm = 0.0
    for i in range(6):
        pm += So[fb + i] * So[u + i]
    # the weight in B: m g_B = R_OB^T (m g_O)
    g = OK.P_MG_O
    for i in range(3):
        mg = So[rob + i] * Po[g] + So[rob + 3 + i] * Po[g + 1] + So[rob + 6 + i] * Po[g + 2]
        pm += mg * So[u + i]
    E = S[s + PO_S_E] + (T - S[s + PO_S_T_PREV]) - dt * pm
    S[s + PO_S_T_PREV] = T
    alpha = 0.0
    now = S[s + PO_S_TIME]
    if E < -P[p + PO_P_MARGIN]:
        if S[s + PO_S_DETECT_T] == 0.0:
            S[s + PO_S_DETECT_T] = now
        if S[s + PO_S_EPISODE_T] == 0.0:
            S[s + PO_S_EPISODE_T] = now  # a new episode
        S[s + PO_S_LAST_ACT_T] = now
        rho2 = P[p + PO_P_RHO2]
        v2 = 0.0
        for i in range(3):
            v2 += Sv[vy + 7 + i] ** 2 + rho2 * Sv[vy + 10 + i] ** 2
        if v2 > 1e-12:
            alpha = min((-P[p + PO_P_MARGIN] - E) / (dt * v2), P[p + PO_P_ALPHA_MAX])
            for i in range(3):
                F[f + i] -= alpha * Sv[vy + 7 + i]
                F[f + 3 + i] -= alpha * rho2 * Sv[vy + 10 + i]
            E += alpha * v2 * dt
            S[s + PO_S_DISSIPATED] += alpha * v2 * dt
        if E < -P[p + PO_P_STOP]:
            S[s + PO_S_STOP] = 1.0
    # an episode ends stop_after in: a stop if the controller still acted in its second half
    after, t0 = P[p + PO_P_AFTER], S[s + PO_S_EPISODE_T]
    if t0 != 0.0 and now - t0 >= after - 0.5 * dt:
        if S[s + PO_S_LAST_ACT_T] >= t0 + 0.5 * after:
            S[s + PO_S_STOP] = 1.0
        else:
            S[s + PO_S_EPISODE_T] = 0.0
    S[s + PO_S_E] = E
    S[s + PO_S_ALPHA] = alpha


def radius_of_gyration_sq(mass: float, inertia_G: np.ndarray) -> float:
    """rho^2 = trace(I_G) / (3 m): the virtual object's mean radius of gyration squared."""
    return float(np.trace(np.asarray(inertia_G, dtype=float).reshape(3, 3))) / (3.0 * mass) \
        if np.asarray(inertia_G).size == 9 else float(np.sum(inertia_G)) / (3.0 * mass)


__all__ = ["PassivityParams", "po_step", "radius_of_gyration_sq", "PO_P_SIZE", "PO_S_SIZE",
           "PO_S_E", "PO_S_ALPHA", "PO_S_DISSIPATED", "PO_S_DETECT_T", "PO_S_STOP",
           "PO_S_EPISODE_T"]
