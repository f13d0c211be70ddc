"""Independent physics for the identification tests: point-mass bodies and analytic motions.

Nothing here uses odv.identification: the wrench is summed over point masses (Newton's law
for each particle, moments about E), the motion is differentiated analytically.
"""

from __future__ import annotations

import numpy as np

G_O = np.array([0.0, 0.0, -9.81])


def point_mass_parameters(masses, points_E):
    """pi of a set of particles, from the definitions (mass, first moment, inertia about E)."""
    m = np.asarray(masses, float)
    r = np.asarray(points_E, float)
    I = np.zeros((3, 3))
    for mi, ri in zip(m, r, strict=True):
        I += mi * (ri @ ri * np.eye(3) - np.outer(ri, ri))
    h = m @ r
    return np.array([m.sum(), *h, I[0, 0], I[0, 1], I[0, 2], I[1, 1], I[1, 2], I[2, 2]])


def point_mass_wrench(masses, points_E, a_E, w_E, dw_E, g_E):
    """F_m_E (N, 6) the robot applies at E: sum over particles of m_i (a_i - g) and moments
    r_i x m_i (a_i - g), a_i = a_E + dw x r_i + w x (w x r_i) (all in E axes)."""
    a_E, w_E, dw_E, g_E = (np.atleast_2d(x) for x in (a_E, w_E, dw_E, g_E))
    f = np.zeros((a_E.shape[0], 3))
    n = np.zeros_like(f)
    for mi, ri in zip(masses, np.asarray(points_E, float), strict=True):
        ai = a_E + np.cross(dw_E, ri) + np.cross(w_E, np.cross(w_E, ri))
        fi = mi * (ai - g_E)
        f += fi
        n += np.cross(ri, fi)
    return np.concatenate([f, n], axis=1)


def rod_object(rod_mass, weight_mass, weight_centre_E, length=0.41, weight_radius=0.03, n=41):
    """A rod from E along -Y_E (n particles) and a weight (6 particles on a sphere shell)."""
    ys = -np.linspace(0.0, length, n)
    pts = [np.array([0.0, y, 0.0]) for y in ys]
    ms = [rod_mass / n] * n
    c = np.asarray(weight_centre_E, float)
    for axis in range(3):
        for sgn in (-1.0, 1.0):
            d = np.zeros(3)
            d[axis] = sgn * weight_radius
            pts.append(c + d)
            ms.append(weight_mass / 6)
    return np.array(ms), np.array(pts)


def random_body(rng, n=8, mass=1.5, size=0.15):
    ms = rng.uniform(0.2, 1.0, n)
    ms *= mass / ms.sum()
    pts = rng.normal(scale=size, size=(n, 3)) + rng.normal(scale=0.1, size=3)
    return ms, pts


# ---- analytic smooth 6-DOF motion: p(t) and R(t) = Rz(a) Ry(b) Rx(c), sums of sinusoids ----

def _rot(axis, ang):
    c, s = np.cos(ang), np.sin(ang)
    R = np.zeros(np.shape(ang) + (3, 3))
    i, j = [(1, 2), (2, 0), (0, 1)][axis]
    R[..., axis, axis] = 1.0
    R[..., i, i], R[..., i, j], R[..., j, i], R[..., j, j] = c, -s, s, c
    return R


def _hat(axis):
    e = np.zeros(3)
    e[axis] = 1.0
    return np.array([[0, -e[2], e[1]], [e[2], 0, -e[0]], [-e[1], e[0], 0]])


class SineMotion:
    """Random sums of sinusoids (rng): position (m) and ZYX angles (rad), exact derivatives."""

    def __init__(self, rng, n_terms=4, pos_amp=0.15, ang_amp=0.6, f_max=1.0):
        self.A = rng.normal(size=(6, n_terms)) / n_terms
        self.A[:3] *= pos_amp
        self.A[3:] *= ang_amp
        self.w = 2 * np.pi * rng.uniform(0.1, f_max, size=(6, n_terms))
        self.ph = rng.uniform(0, 2 * np.pi, size=(6, n_terms))

    def coords(self, t):
        t = np.asarray(t, float)[:, None, None]
        arg = self.w * t + self.ph
        x = (self.A * np.sin(arg)).sum(-1)
        xd = (self.A * self.w * np.cos(arg)).sum(-1)
        xdd = -(self.A * self.w**2 * np.sin(arg)).sum(-1)
        return x, xd, xdd

    def state(self, t):
        """p_OE, R_OE, a_OE_E, w_OE_E, dw_OE_E, g_E at times t."""
        x, xd, xdd = self.coords(t)
        axes = (2, 1, 0)  # Rz(a) Ry(b) Rx(c)
        Rs = [_rot(ax, x[:, 3 + k]) for k, ax in enumerate(axes)]
        H = [_hat(ax) for ax in axes]
        # dR_k = R_k H_k qd_k; ddR_k = R_k (H_k qdd_k + H_k^2 qd_k^2)
        dRs = [Rs[k] @ H[k] * xd[:, 3 + k, None, None] for k in range(3)]
        ddRs = [Rs[k] @ (H[k] * xdd[:, 3 + k, None, None]
                         + H[k] @ H[k] * xd[:, 3 + k, None, None] ** 2) for k in range(3)]
        R = Rs[0] @ Rs[1] @ Rs[2]
        dR = dRs[0] @ Rs[1] @ Rs[2] + Rs[0] @ dRs[1] @ Rs[2] + Rs[0] @ Rs[1] @ dRs[2]
        ddR = (ddRs[0] @ Rs[1] @ Rs[2] + Rs[0] @ ddRs[1] @ Rs[2] + Rs[0] @ Rs[1] @ ddRs[2]
               + 2 * (dRs[0] @ dRs[1] @ Rs[2] + dRs[0] @ Rs[1] @ dRs[2]
                      + Rs[0] @ dRs[1] @ dRs[2]))
        Rt = np.swapaxes(R, -1, -2)
        W = Rt @ dR
        w = np.stack([W[:, 2, 1], W[:, 0, 2], W[:, 1, 0]], -1)
        DW = Rt @ ddR - W @ W
        dw = np.stack([DW[:, 2, 1], DW[:, 0, 2], DW[:, 1, 0]], -1)
        a_E = np.einsum("nji,nj->ni", R, xdd[:, :3])
        g_E = np.einsum("nji,j->ni", R, G_O)
        return x[:, :3], R, a_E, w, dw, g_E
