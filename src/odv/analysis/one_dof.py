"""1-DOF stability analysis of the easy and DOB implementations (paper Sec. III-A, Table I).

Block diagram (Figs. 5 and 6 are not in the text; inferred, derivation in
``docs/one_dof_analysis.md``)::

    plant        m s^2 x = f_m + f_a                       P(s) = 1/(m s^2)
    VIM          x_ref = V(s) f_a_hat                      V(s) = 1/(m_d s^2 + d_d s + k_d)
    controller   f_m = C(s) (x_ref - x)   [- f_a_hat]      C(s): first-order lead-lag
    easy         f_a_hat = -Q(s) f_m_meas                  (Fig. 5)
    DOB          f_a_hat = Q(s) (m s^2 x - f_m_meas)       (Fig. 6)

``f_m_meas`` is the F/T-sensor reading of f_m (delayed by ``delay_samples`` in the sampled
analysis). The bracketed ``- f_a_hat`` (disturbance compensation) is what turns the DOB loop
into eq. (12); the variant without it is reported as ``dob_nocomp``.

Everything is built with python-control: the blocks as ``ct.tf('s')`` algebra, the closed-loop
transfer functions f_a -> x as algebra reduced with ``ct.minreal`` and, independently, the whole
block diagram with ``ct.interconnect``, whose state matrix holds every internal mode. Stability
is judged on those internal modes; ``ct.minreal`` is checked against them (it may only cancel
pairs that the interconnection shows to be cancelled).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

import control as ct
import numpy as np
import scipy.signal

from odv import validation as v
from odv.errors import ParameterError

LOOPS = ("V", "easy", "dob", "dob_nocomp")
"""Loop names: the reference model itself, the easy implementation (Fig. 5, corrected eq. 11),
the DOB implementation with disturbance compensation (eq. 12), the DOB without it."""


@dataclass(frozen=True)
class OneDofParams:
    """Parameters of the 1-DOF loops (defaults: Table I light-mass case, Fig. 8).

    mass [kg] real object m; virtual_mass [kg] m_d; virtual_damping [N s/m] d_d and
    virtual_stiffness [N/m] k_d, each ``None`` to design it from ``virtual_wn_hz`` [Hz] and
    ``virtual_zeta`` (d_d = 2 zeta wn m_d, k_d = wn^2 m_d); crossover_hz [Hz] 0 dB crossover of
    P C; phase_margin_deg [deg] phase margin of P C (= maximum lead of C); q_hz [Hz] and q_zeta:
    natural frequency and damping ratio of Q(s); dt [s] control period of the sampled loops;
    delay_samples: integer delay of the force measurement in the sampled loops.
    """

    mass: float = 20.0
    virtual_mass: float = 1.0
    virtual_damping: float | None = None
    virtual_stiffness: float | None = None
    virtual_wn_hz: float = 0.5
    virtual_zeta: float = 0.7
    crossover_hz: float = 15.0
    phase_margin_deg: float = 45.0
    q_hz: float = 20.0
    q_zeta: float = 1.2
    dt: float = 0.002
    delay_samples: int = 0

    def __post_init__(self) -> None:
        s = object.__setattr__
        s(self, "mass", v.in_range("mass", self.mass, 1e-3, 1e4, "kg"))
        s(self, "virtual_mass", v.in_range("virtual_mass", self.virtual_mass, 1e-3, 1e4, "kg"))
        if self.virtual_damping is not None:
            s(
                self,
                "virtual_damping",
                v.in_range("virtual_damping", self.virtual_damping, 0.0, 1e9, "N s/m"),
            )
        if self.virtual_stiffness is not None:
            s(
                self,
                "virtual_stiffness",
                v.in_range("virtual_stiffness", self.virtual_stiffness, 0.0, 1e9, "N/m"),
            )
        s(self, "virtual_wn_hz", v.in_range("virtual_wn_hz", self.virtual_wn_hz, 1e-3, 1e3, "Hz"))
        s(self, "virtual_zeta", v.in_range("virtual_zeta", self.virtual_zeta, 1e-3, 100.0))
        s(self, "crossover_hz", v.in_range("crossover_hz", self.crossover_hz, 1e-2, 1e6, "Hz"))
        pm = v.finite("phase_margin_deg", self.phase_margin_deg)
        if not 0.0 < pm < 90.0:
            raise ParameterError(
                "phase_margin_deg", "must be in (0, 90) deg", self.phase_margin_deg
            )
        s(self, "phase_margin_deg", pm)
        s(self, "q_hz", v.in_range("q_hz", self.q_hz, 1e-2, 1e6, "Hz"))
        s(self, "q_zeta", v.in_range("q_zeta", self.q_zeta, 1e-3, 100.0))
        s(self, "dt", v.in_range("dt", self.dt, 1e-6, 1.0, "s"))
        s(self, "delay_samples", v.integer("delay_samples", self.delay_samples, minimum=0))
        v.within_limit("one_dof_delay", self.delay_samples, "delay_samples", self.delay_samples)
        nyquist = 0.5 / self.dt
        for key in ("crossover_hz", "q_hz"):
            if getattr(self, key) >= nyquist:
                raise ParameterError(
                    key,
                    f"must be below the Nyquist frequency 1/(2 dt) = {nyquist:g} Hz",
                    getattr(self, key),
                )

    # Designed or given VIM coefficients (Table I: d_d = 2*0.7*pi*m_d, k_d = pi^2*m_d).
    @property
    def d_d(self) -> float:
        if self.virtual_damping is not None:
            return self.virtual_damping
        return 2.0 * self.virtual_zeta * (2.0 * math.pi * self.virtual_wn_hz) * self.virtual_mass

    @property
    def k_d(self) -> float:
        if self.virtual_stiffness is not None:
            return self.virtual_stiffness
        return (2.0 * math.pi * self.virtual_wn_hz) ** 2 * self.virtual_mass

    def with_virtual_mass(self, virtual_mass: float) -> OneDofParams:
        """Same loop, another m_d, V re-designed for ``virtual_wn_hz`` and ``virtual_zeta``."""
        return dataclasses.replace(
            self, virtual_mass=virtual_mass, virtual_damping=None, virtual_stiffness=None
        )

    def to_dict(self) -> dict[str, Any]:
        out = dataclasses.asdict(self)
        out["d_d"] = self.d_d
        out["k_d"] = self.k_d
        return out


@dataclass(frozen=True)
class LeadLag:
    """C(s) = K (1 + s/w_z) / (1 + s/w_p): maximum phase lead phi_m at w_c = sqrt(w_z w_p).

    alpha = w_z/w_p from sin(phi_m) = (1 - alpha)/(1 + alpha); P(s) = 1/(m s^2) has phase
    -180 deg everywhere, so the phase margin at w_c equals phi_m; K sets |P C|(j w_c) = 1:
    |C(j w_c)| = K / sqrt(alpha), hence K = m w_c^2 sqrt(alpha).
    """

    gain: float
    w_z: float
    w_p: float
    alpha: float


def design_lead_lag(params: OneDofParams) -> LeadLag:
    w_c = 2.0 * math.pi * params.crossover_hz
    sin_phi = math.sin(math.radians(params.phase_margin_deg))
    alpha = (1.0 - sin_phi) / (1.0 + sin_phi)
    return LeadLag(
        gain=params.mass * w_c**2 * math.sqrt(alpha),
        w_z=w_c * math.sqrt(alpha),
        w_p=w_c / math.sqrt(alpha),
        alpha=alpha,
    )


@dataclass(frozen=True)
class Blocks:
    """The SISO blocks of one loop; ``dt`` is 0 for continuous time. ``Qa`` is Q(s) m s^2 (the
    DOB's acceleration branch), sharing Q's denominator. ``D`` is the delay on f_m_meas."""

    P: ct.TransferFunction
    C: ct.TransferFunction
    V: ct.TransferFunction
    Q: ct.TransferFunction
    Qa: ct.TransferFunction
    D: ct.TransferFunction
    dt: float


def continuous_blocks(params: OneDofParams) -> Blocks:
    s = ct.tf("s")
    ll = design_lead_lag(params)
    w_q = 2.0 * math.pi * params.q_hz
    P = 1 / (params.mass * s**2)
    C = ll.gain * (1 + s / ll.w_z) / (1 + s / ll.w_p)
    V = 1 / (params.virtual_mass * s**2 + params.d_d * s + params.k_d)
    Q = w_q**2 / (s**2 + 2 * params.q_zeta * w_q * s + w_q**2)
    Qa = Q * params.mass * s**2
    return Blocks(
        P=P, C=C, V=V, Q=Q, Qa=ct.minreal(Qa, verbose=False), D=ct.tf([1.0], [1.0]), dt=0.0
    )


# ---------------------------------------------------------------- closed loops (tf algebra)


def loop_formulas(
    P: Any, C: Any, V: Any, Q: Any, Qa: Any, D: Any, collapse: bool
) -> dict[str, Any]:
    """f_a -> x for each loop as algebra on the blocks (transfer functions, or their complex
    frequency responses evaluated pointwise).

    easy:        P (1 + C V Q D) / (1 + P C + C V Q D)              (eq. 11 corrected)
    dob:         P (1 + (C V - 1) Q D) / (1 + (C V - 1) Q D - P ((C V - 1) Qa - C))
    dob_nocomp:  P (1 + C V Q D) / (1 + C V Q D - P (C V Qa - C))
    With D = 1 and P Qa = Q (continuous time, ``collapse``) the DOB denominators are 1 + P C,
    giving eq. (12) and P (1 + C V Q) / (1 + P C).
    """
    easy = P * (1 + C * V * Q * D) / (1 + P * C + C * V * Q * D)  # eq. (11), corrected
    if collapse:
        dob = P * ((1 - Q) + C * V * Q) / (1 + P * C)  # eq. (12)
        dob_nocomp = P * (1 + C * V * Q) / (1 + P * C)
    else:
        dob = P * (1 + (C * V - 1) * Q * D) / (1 + (C * V - 1) * Q * D - P * ((C * V - 1) * Qa - C))
        dob_nocomp = P * (1 + C * V * Q * D) / (1 + C * V * Q * D - P * (C * V * Qa - C))
    return {"V": V, "easy": easy, "dob": dob, "dob_nocomp": dob_nocomp}


def closed_loop_tfs(b: Blocks) -> dict[str, ct.TransferFunction]:
    """Continuous time: the loop transfer functions by ``ct.tf('s')`` algebra (not reduced)."""
    if b.dt != 0.0:
        raise ValueError("closed_loop_tfs is the continuous-time algebra; see transfer_function")
    return loop_formulas(b.P, b.C, b.V, b.Q, b.Qa, b.D, collapse=True)


def block_response(b: Blocks, f_hz: np.ndarray) -> dict[str, np.ndarray]:
    """Complex frequency responses of the blocks at ``f_hz`` [Hz]."""
    w = 2 * np.pi * np.asarray(f_hz, dtype=float)
    x = 1j * w if b.dt == 0.0 else np.exp(1j * w * b.dt)
    return {k: np.ravel(getattr(b, k)(x)) for k in ("P", "C", "V", "Q", "Qa", "D")}


def loop_response(b: Blocks, f_hz: np.ndarray) -> dict[str, np.ndarray]:
    """f_a -> x frequency responses from the loop algebra evaluated pointwise (no polynomial
    products: well conditioned at any order and delay)."""
    r = block_response(b, f_hz)
    return loop_formulas(**r, collapse=b.dt == 0.0)


# ---------------------------------------------------------------- block diagram (interconnect)


def _dob_block(b: Blocks) -> ct.StateSpace:
    """f_a_hat = (Qa x - Q f_m_meas) as ONE 2-input filter with Q's two states (observer form)."""
    den = np.asarray(b.Q.den[0][0], dtype=float)
    num_a = np.asarray(b.Qa.num[0][0], dtype=float)
    num_q = -np.asarray(b.Q.num[0][0], dtype=float)
    den_a = np.asarray(b.Qa.den[0][0], dtype=float)
    # Qa and Q share their denominator (up to scale); bring both onto `den`.
    scale = den_a[0] / den[0]
    if not np.allclose(den_a / scale, den, rtol=1e-9, atol=0.0):
        raise RuntimeError("Q and Q m s^2 must share a denominator")
    num_a = num_a / scale
    n = len(den)
    nums = np.vstack([np.pad(num_a, (n - len(num_a), 0)), np.pad(num_q, (n - len(num_q), 0))])
    A, B, Cm, Dm = scipy.signal.tf2ss(nums, den)  # 1 input -> 2 outputs, controllable form
    kw = {} if b.dt == 0.0 else {"dt": b.dt}
    return ct.ss(A.T, Cm.T, B.T, Dm.T, inputs=["x", "fm_meas"], outputs="fa_hat", name="dob", **kw)


def interconnection(b: Blocks, loop: str) -> ct.StateSpace:
    """The whole block diagram of ``loop`` from f_a to x; its state matrix holds every mode."""
    if loop == "V":
        return ct.ss(b.V)
    kw: dict[str, Any] = {} if b.dt == 0.0 else {"dt": b.dt}
    P = ct.ss(b.P, inputs="f", outputs="x", name="P")
    C = ct.ss(b.C, inputs="e", outputs="u", name="C")
    V = ct.ss(b.V, inputs="fa_hat", outputs="x_ref", name="V")
    D = ct.ss(b.D, inputs="fm", outputs="fm_meas", name="D")
    plant_in = ct.summing_junction(["fm", "fa"], "f", name="sum_f", **kw)
    error = ct.summing_junction(["x_ref", "-x"], "e", name="sum_e", **kw)
    if loop == "easy":
        est = ct.ss(-b.Q, inputs="fm_meas", outputs="fa_hat", name="easy")
    else:
        est = _dob_block(b)
    comp = ["u", "-fa_hat"] if loop == "dob" else ["u"]
    force = ct.summing_junction(comp, "fm", name="sum_fm", **kw)
    return ct.interconnect(
        [P, C, V, D, plant_in, error, est, force], inputs="fa", outputs="x", name=loop
    )


# ---------------------------------------------------------------- poles -> numbers


def mode_table(poles: np.ndarray, dt: float = 0.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(s-plane equivalent pole, natural frequency [rad/s], damping ratio) per pole, as
    ``ct.damp`` computes them; discrete poles are mapped by s = ln(z)/dt. Poles at z = 0 (pure
    delay) map to s = -inf and are returned with wn = inf, zeta = 1."""
    p = np.asarray(poles, dtype=complex)
    if dt > 0.0:
        with np.errstate(divide="ignore"):
            sp = np.where(np.abs(p) > 1e-300, np.log(np.where(p == 0, 1, p)) / dt, -np.inf)
    else:
        sp = p
    wn = np.abs(sp)
    with np.errstate(invalid="ignore", divide="ignore"):
        zeta = np.where(np.isfinite(wn) & (wn > 0), -sp.real / np.where(wn > 0, wn, 1), 1.0)
    zeta = np.where(np.isfinite(sp), zeta, 1.0)
    return sp, wn, zeta


@dataclass(frozen=True)
class LoopResult:
    """One closed loop f_a -> x.

    stable: every internal mode strictly stable (Re s < 0, or |z| < 1);
    poles: the internal closed-loop poles (s or z plane), sorted by natural frequency;
    dominant_wn_hz, dominant_zeta: the slowest complex-conjugate pole pair (the smallest natural
    frequency among poles with Im s > 0; a real pole if there is no pair);
    least_damped_wn_hz, least_damped_zeta: the mode with the smallest damping ratio (for an
    unstable loop, the one that diverges fastest relative to its frequency);
    spectral_abscissa: max Re s over the modes [1/s] (> 0: unstable);
    tf: minimal transfer function f_a -> x.
    """

    name: str
    stable: bool
    poles: np.ndarray
    dominant_wn_hz: float
    dominant_zeta: float
    least_damped_wn_hz: float
    least_damped_zeta: float
    spectral_abscissa: float
    tf: ct.TransferFunction = field(repr=False)

    def to_dict(self) -> dict[str, Any]:
        return {
            "stable": self.stable,
            "dominant_wn_hz": self.dominant_wn_hz,
            "dominant_zeta": self.dominant_zeta,
            "least_damped_wn_hz": self.least_damped_wn_hz,
            "least_damped_zeta": self.least_damped_zeta,
            "spectral_abscissa": self.spectral_abscissa,
            "poles": [[float(p.real), float(p.imag)] for p in self.poles],
        }


@dataclass(frozen=True)
class Result:
    """Analysis of the four loops for one parameter set; ``dt`` is 0 for continuous time."""

    params: OneDofParams
    dt: float
    loops: dict[str, LoopResult]

    def __getitem__(self, name: str) -> LoopResult:
        return self.loops[name]

    def to_dict(self) -> dict[str, Any]:
        return {
            "time": "continuous" if self.dt == 0.0 else "sampled",
            "dt": self.dt,
            "delay_samples": 0 if self.dt == 0.0 else self.params.delay_samples,
            "loops": {k: r.to_dict() for k, r in self.loops.items()},
        }


def loop_result(name: str, internal: np.ndarray, tf: ct.TransferFunction, dt: float) -> LoopResult:
    sp, wn, zeta = mode_table(internal, dt)
    order = np.argsort(wn, kind="stable")
    internal, sp, wn, zeta = internal[order], sp[order], wn[order], zeta[order]
    finite = np.isfinite(wn)
    if not finite.any():  # every pole underflowed to z = 0: no mode has a frequency
        raise ParameterError("dt", f"sampled at {dt:g} s, every mode of the {name} loop lies "
                             "at z = 0 (a pure delay): the period is too long for these "
                             "dynamics", dt)
    tol = 1e-9 * np.maximum(wn, 1.0)
    pair = finite & (sp.imag > tol)
    pick = np.flatnonzero(pair)
    i_dom = int(pick[0]) if pick.size else int(np.flatnonzero(finite)[0])
    i_least = int(np.argmin(np.where(finite, zeta, np.inf)))
    stable = bool(np.all(np.abs(internal) < 1.0)) if dt > 0 else bool(np.all(internal.real < 0))
    return LoopResult(
        name=name,
        stable=stable,
        poles=internal,
        dominant_wn_hz=float(wn[i_dom] / (2 * math.pi)),
        dominant_zeta=float(zeta[i_dom]),
        least_damped_wn_hz=float(wn[i_least] / (2 * math.pi)),
        least_damped_zeta=float(zeta[i_least]),
        spectral_abscissa=float(np.max(np.where(finite, sp.real, -np.inf))),
        tf=tf,
    )


def checked_minreal(
    raw: ct.TransferFunction, sys: ct.StateSpace, n_freq: int = 60
) -> ct.TransferFunction:
    """``ct.minreal(raw)``, verified against the interconnection ``sys``: the reduced transfer
    function must have the same frequency response, and each of its poles must be an internal
    mode (minreal may drop only pairs that really cancel, never a true pole)."""
    dt = 0.0 if not raw.dt else float(raw.dt)
    top = 0.45 / dt if dt else 1e3
    w = 2 * np.pi * np.logspace(-2, math.log10(top), n_freq)
    g_sys = np.ravel(sys(1j * w) if not dt else sys(np.exp(1j * w * dt)))
    modes = np.linalg.eigvals(sys.A) if sys.nstates else np.zeros(0)

    def faithful(red: ct.TransferFunction) -> str:
        g_red = np.ravel(red(1j * w) if not dt else red(np.exp(1j * w * dt)))
        if not np.allclose(g_red, g_sys, rtol=1e-5, atol=1e-9 * np.max(np.abs(g_sys))):
            return f"minreal changed the frequency response of {sys.name}"
        for p in ct.poles(red):
            if modes.size == 0 or np.min(np.abs(modes - p)) > 1e-4 * max(1.0, abs(p)):
                return f"minreal left a pole {p} that is not a mode of {sys.name}"
        return ""

    # minreal's default tolerance can cancel a pole-zero pair that is close but not exact
    # (m = 30 kg, m_d = 0.625 kg), and too tight a one leaves a pair that does cancel: the
    # first tolerance whose result keeps the response and only the true modes. Where the tf
    # algebra's split double roots sit closer than a true near-cancellation (m = 27 kg,
    # m_d = 0.5 kg: a pole at -39.1161 beside a zero at -39.1166), no tolerance separates
    # them; the interconnection's own transfer function, of its order, has no such pairs.
    why = ""
    for source in (raw, None):
        if source is None:
            source = ct.ss2tf(sys)
        for tol in (None, 1e-4, 1e-5, 1e-6, 1e-7, 1e-8, 1e-9, 1e-10, 1e-3):
            red = ct.minreal(source, tol=tol, verbose=False)
            why = faithful(red)
            if not why:
                return red
    raise RuntimeError(why)


def analyze_blocks(params: OneDofParams, b: Blocks) -> Result:
    # Continuous: tf algebra + checked ct.minreal. Sampled: products of polynomials with
    # clusters of roots near z = 1 (ZOH double integrator, 0.5 Hz VIM at 500 Hz) lose all
    # accuracy in tf algebra, so the transfer function is taken from the interconnection
    # (order 7 + N) instead; the loop algebra is checked against it pointwise in frequency
    # (loop_response, tests/test_analysis_sampled.py).
    raws = closed_loop_tfs(b) if b.dt == 0.0 else None
    loops: dict[str, LoopResult] = {}
    for name in LOOPS:
        sys = interconnection(b, name)
        internal = np.linalg.eigvals(sys.A) if sys.nstates else np.zeros(0, complex)
        if raws is not None:
            try:
                tf = checked_minreal(raws[name], sys)
            except RuntimeError as err:  # the tf algebra's roots are lost in rounding
                raise ParameterError(
                    "one-dof parameters", f"{err}: its poles and zeros cannot be told apart "
                    f"in double precision at these values (m_d/m = "
                    f"{params.virtual_mass / params.mass:.3g}); values nearer Table I's work"
                ) from None
        else:
            # Built from minimal blocks with no exact cancellation (P Qa != Q once sampled);
            # ct.minreal's default tolerance would cancel near pole-zero pairs close to z = 1
            # and change the response (checked_minreal catches that), so it is not applied.
            tf = ct.ss2tf(sys)
        loops[name] = loop_result(name, internal.astype(complex), tf, b.dt)
    return Result(params=params, dt=b.dt, loops=loops)


def analyze_continuous(params: OneDofParams) -> Result:
    """Continuous-time analysis of Sec. III-A (``delay_samples`` and ``dt`` are not used)."""
    return analyze_blocks(params, continuous_blocks(params))
