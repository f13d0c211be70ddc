"""Sensor models between the simulator's truth and the controller (all run at the control rate).

* :class:`ForceTorqueSensor`: the 6-axis F/T sensor at E. Sampling period = an integer number of
  control periods (zero-order hold between samples), transport delay in samples, bias and
  Gaussian noise per axis, quantisation (resolution per axis) and saturation (range per axis).
  Defaults: an ATI Mini45 SI-290-10 class sensor (numbers and sources in
  docs/testbed_model.md).
* :class:`Encoders`: joint encoders with a resolution in counts/rev; the velocity either by
  backward finite differences of the quantised positions (as the paper), optionally through a
  first-order low-pass, or by an alpha-beta (steady-state Kalman / Luenberger) observer.

Each block = frozen validated params + ``dt`` (control period) with ``reset()``/``step()``;
noise comes from a seeded ``numpy.random.Generator`` owned by the block. The arithmetic is that
of odv.sim.kernels: a block holds the kernels' arrays (``P``, ``S``) and calls them, and the
compiled plant (odv.sim.loop) runs the same kernels on the same arrays.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from odv import validation as val
from odv.errors import ParameterError
from odv.sim import kernels as K

Array = NDArray[np.float64]

# ATI Mini45, calibration SI-290-10 (ATI Industrial Automation F/T catalogue / product page):
# range Fx, Fy 290 N, Fz 580 N, Tx, Ty, Tz 10 N m; resolution (16-bit DAQ) 1/8 N, 1/8 N,
# 1/8 N, 1/376 N m, 1/376 N m, 1/752 N m. See docs/testbed_model.md for the caveats.
MINI45_RANGE = (290.0, 290.0, 580.0, 10.0, 10.0, 10.0)
MINI45_RESOLUTION = (1 / 8, 1 / 8, 1 / 8, 1 / 376, 1 / 376, 1 / 752)
#: noise (1 sigma) of the order of the resolution; residual bias after taring (our choice)
MINI45_NOISE_STD = (0.06, 0.06, 0.10, 2.0e-3, 2.0e-3, 1.5e-3)
MINI45_BIAS = (0.10, -0.10, 0.20, 3.0e-3, -3.0e-3, 2.0e-3)
#: the largest noise, bias or resolution of a reading (N, N m): beyond any F/T sensor's range
MAX_READING = 1e6
#: the finest quantisation step (N, N m): far below any F/T sensor's (the finest resolve of the
#: order of 1e-4 N); a subnormal one overflowed F / resolution: every reading was the range
MIN_RESOLUTION = 1e-9
#: the longest F/T sampling period in control periods: 1 s at 1 kHz. An F/T sensor used for
#: force control samples at hundreds of Hz to kHz; between samples the force loop runs on a
#: held reading, so a longer period renders nothing (and is a typo: 1e9 ran as a constant)
MAX_PERIOD_STEPS = 1000
#: the highest filter cut-off (Hz): the Nyquist frequency of the fastest control period odv
#: runs (control_dt >= physics_dt >= 10 us). A sampled filter cannot cut off above its
#: samples' Nyquist frequency; each block also checks that of its own rate (check_rate)
MAX_FILTER_HZ = 50_000.0
#: the finest encoder: 32-bit absolute rotary encoders (4.3e9 counts a revolution, 1.5 nrad
#: a count) are the finest made; more counts are a typo (or overflow the resolution)
MAX_COUNTS_PER_REV = 2**32


def _cutoff(key: str, value: object) -> float:
    """A filter cut-off in Hz: 0 (none) or up to MAX_FILTER_HZ."""
    hz = val.nonnegative(key, value, "Hz")
    if hz > MAX_FILTER_HZ:
        raise ParameterError(key, f"must be <= {MAX_FILTER_HZ:g} Hz (the Nyquist frequency of "
                             "the fastest control rate; 0 = no filter)", value)
    return hz


def _below_nyquist(key: str, hz: float, T: float, what: str) -> None:
    if hz > 0.0 and hz >= 0.5 / T:
        raise ParameterError(key, f"must be below {0.5 / T:g} Hz, the Nyquist frequency of "
                             f"{what} = {T:g} s (a sampled filter cannot cut off higher; "
                             "0 = no filter)", hz)


def _vec(key: str, value: ArrayLike, n: int, rule: str) -> tuple[float, ...]:
    arr = val.finite_array(key, value, (n,))
    if rule == ">0" and np.any(arr <= 0.0):
        raise ParameterError(key, "must be > 0 on every axis", value)
    if rule == ">=0" and np.any(arr < 0.0):
        raise ParameterError(key, "must be >= 0 on every axis", value)
    return tuple(float(x) for x in arr)


@dataclass(frozen=True)
class ForceTorqueSensorParams:
    """6-axis F/T sensor, axes [fx, fy, fz, nx, ny, nz] in the sensor frame (E). SI units.

    ``period_steps``: sampling period in control periods (>= 1); ``delay_samples``: transport
    delay in sensor samples (>= 0); ``noise_std``/``bias``: per axis; ``resolution``: the
    quantisation step per axis (0 = no quantisation); ``range``: saturation |value| per axis
    (``inf`` allowed = no saturation); ``seed``: for the noise generator; ``lowpass_hz``: the
    sensor's own first-order low-pass cut-off (0 = none; a Net F/T-class sensor has a
    selectable one), discretised exactly at the sampling period.
    """

    period_steps: int = 1
    delay_samples: int = 1
    noise_std: tuple[float, ...] = MINI45_NOISE_STD
    bias: tuple[float, ...] = MINI45_BIAS
    resolution: tuple[float, ...] = MINI45_RESOLUTION
    range: tuple[float, ...] = MINI45_RANGE
    seed: int = 0
    lowpass_hz: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "period_steps", val.integer("period_steps", self.period_steps, 1))
        if self.period_steps > MAX_PERIOD_STEPS:
            raise ParameterError("period_steps", f"must be <= {MAX_PERIOD_STEPS} control periods "
                                 "(an F/T sensor for force control samples at 100s of Hz)",
                                 self.period_steps)
        object.__setattr__(
            self, "delay_samples", val.integer("delay_samples", self.delay_samples, 0)
        )
        val.within_limit("delay_samples", self.delay_samples, "delay_samples", self.delay_samples)
        object.__setattr__(self, "noise_std", _vec("noise_std", self.noise_std, 6, ">=0"))
        object.__setattr__(self, "bias", _vec("bias", self.bias, 6, ""))
        object.__setattr__(self, "resolution", _vec("resolution", self.resolution, 6, ">=0"))
        for key in ("noise_std", "bias", "resolution"):  # absurd magnitudes (a typo, 1e308)
            val.at_most(key, getattr(self, key), MAX_READING, "N or N m")
        if any(0.0 < r < MIN_RESOLUTION for r in self.resolution):
            raise ParameterError("resolution", f"must be 0 (none) or >= {MIN_RESOLUTION:g} N "
                                 "or N m on every axis (finer than any F/T sensor's)",
                                 self.resolution)
        rng = np.array(self.range, dtype=float)
        if rng.shape != (6,) or np.any(np.isnan(rng)) or np.any(rng <= 0.0):
            raise ParameterError("range", "must be 6 values > 0 (inf = no saturation)", self.range)
        object.__setattr__(self, "range", tuple(float(x) for x in rng))
        object.__setattr__(self, "seed", val.integer("seed", self.seed, 0))
        if self.seed >= 2**63:  # a TOML integer (scenario.toml, a sweep's column) is 64-bit
            raise ParameterError("seed", "must be < 2^63", self.seed)
        object.__setattr__(self, "lowpass_hz", _cutoff("lowpass_hz", self.lowpass_hz))

    def check_rate(self, dt: float) -> None:
        """The low-pass filters the samples, one every ``period_steps`` control periods ``dt``:
        its cut-off must be below their Nyquist frequency 1 / (2 period_steps dt)."""
        _below_nyquist("lowpass_hz", self.lowpass_hz, self.period_steps * dt,
                       "its sampling period period_steps x control_dt")

    @classmethod
    def ideal(cls) -> ForceTorqueSensorParams:
        """Sampled every control period, no delay, noise, bias, quantisation or saturation."""
        return cls(
            period_steps=1,
            delay_samples=0,
            noise_std=(0.0,) * 6,
            bias=(0.0,) * 6,
            resolution=(0.0,) * 6,
            range=(math.inf,) * 6,
        )


class ForceTorqueSensor:
    """``step(F_true) -> F_meas`` once per control period ``dt``.

    A new sample is taken every ``period_steps`` calls (the first call takes one); the output
    is the sample taken ``delay_samples`` samples earlier, held until the next sample. Before
    enough samples exist the buffer holds the first one (no start-up jump).
    Measurement of a sample: clip(quantise(F + bias + noise), +-range).

    The block owns the arrays of odv.sim.kernels.ft_step: ``P``, ``S`` and ``noise`` (the
    normals of the coming samples, drawn from the seeded generator in order, 6 a sample);
    :meth:`step` calls the kernel, which the compiled plant (odv.sim.loop) runs on the same
    arrays after :meth:`draw_noise` drew the noise of the whole run.
    """

    #: samples of noise drawn at a time when stepped from Python
    NOISE_CHUNK = 256

    def __init__(self, params: ForceTorqueSensorParams, dt: float) -> None:
        self.params = params
        self.dt = val.positive("dt", dt, "s")
        params.check_rate(self.dt)
        p = params
        self.P = np.zeros(K.FTP_SIZE)
        self.P[K.FTP_PERIOD] = p.period_steps
        self.P[K.FTP_NOISY] = float(any(p.noise_std))
        self.P[K.FTP_BIAS:K.FTP_BIAS + 6] = p.bias
        self.P[K.FTP_STD:K.FTP_STD + 6] = p.noise_std
        self.P[K.FTP_RES:K.FTP_RES + 6] = p.resolution
        self.P[K.FTP_RANGE:K.FTP_RANGE + 6] = p.range
        T = p.period_steps * self.dt
        self.P[K.FTP_LP] = 1.0 - math.exp(-2.0 * math.pi * p.lowpass_hz * T) \
            if p.lowpass_hz > 0.0 else 0.0
        self.S = np.zeros(K.FTS_BUF + 6 * (p.delay_samples + 1))
        self.reset()

    @property
    def delay(self) -> float:
        """Transport delay in seconds (delay_samples x sampling period)."""
        return self.params.delay_samples * self.params.period_steps * self.dt

    def reset(self, seed: int | None = None) -> None:
        """Empty the delay line, restart the sample clock and the noise generator."""
        self._rng = np.random.default_rng(self.params.seed if seed is None else seed)
        self.noise = np.zeros((0, 6))
        self.S[:] = 0.0

    def draw_noise(self, samples: int) -> None:
        """Draw now the noise of (at least) the next ``samples`` samples into ``noise`` (the
        rows not used yet are kept first, so the sequence does not depend on when it is
        drawn)."""
        if self.P[K.FTP_NOISY] == 0.0:
            return
        left = self.noise[int(self.S[K.FTS_NOISE]):]
        if left.shape[0] < samples:
            self.noise = np.concatenate(
                [left, self._rng.standard_normal((samples - left.shape[0], 6))])
            self.S[K.FTS_NOISE] = 0.0

    @property
    def reading(self) -> Array:
        """The reading of the last call, [f; n] (a view into ``S``)."""
        return self.S[K.FTS_OUT:K.FTS_OUT + 6]

    def step(self, F_true: ArrayLike) -> Array:
        """The measured wrench (6,) for this control period (a new array)."""
        F = np.ascontiguousarray(F_true, dtype=np.float64).reshape(6)
        if self.S[K.FTS_NOISE] >= self.noise.shape[0]:
            self.draw_noise(self.NOISE_CHUNK)
        K.ft_step(self.P, self.S, self.noise, F, 0, 3)
        return self.reading.copy()


VELOCITY_METHODS = ("difference", "alpha_beta")


@dataclass(frozen=True)
class EncoderParams:
    """Joint encoders and velocity estimation.

    ``counts_per_rev``: resolution (0 = ideal, unquantised); ``velocity``: ``"difference"``
    (backward difference of the quantised positions, eq. (28)'s velocities as in the paper)
    or ``"alpha_beta"``; ``filter_cutoff_hz``: optional first-order low-pass on the
    differenced velocity (0 = none); ``alpha``/``beta``: gains of the alpha-beta observer.
    """

    counts_per_rev: int = 1_024_000
    velocity: str = "difference"
    filter_cutoff_hz: float = 0.0
    alpha: float = 0.5
    beta: float = 0.15

    def __post_init__(self) -> None:
        object.__setattr__(
            self, "counts_per_rev", val.integer("counts_per_rev", self.counts_per_rev, 0)
        )
        if self.counts_per_rev > MAX_COUNTS_PER_REV:
            raise ParameterError("counts_per_rev", f"must be <= 2^32 = {MAX_COUNTS_PER_REV} "
                                 "(the finest encoders are 32-bit; 0 = ideal)",
                                 self.counts_per_rev)
        val.one_of("velocity", self.velocity, VELOCITY_METHODS)
        object.__setattr__(
            self, "filter_cutoff_hz", _cutoff("filter_cutoff_hz", self.filter_cutoff_hz)
        )
        a = val.finite("alpha", self.alpha)
        b = val.finite("beta", self.beta)
        # stability of the alpha-beta filter: 0 < alpha < 2, 0 < beta < 4 - 2 alpha
        if not 0.0 < a < 2.0:
            raise ParameterError("alpha", "must be in (0, 2)", self.alpha)
        if not 0.0 < b < 4.0 - 2.0 * a:
            raise ParameterError("beta", "must be in (0, 4 - 2 alpha)", self.beta)
        object.__setattr__(self, "alpha", a)
        object.__setattr__(self, "beta", b)

    def check_rate(self, dt: float) -> None:
        """The velocity low-pass runs at the control period ``dt``: its cut-off must be below
        the Nyquist frequency 1 / (2 dt) (Tustin maps any higher one below it)."""
        if self.velocity == "difference":
            _below_nyquist("filter_cutoff_hz", self.filter_cutoff_hz, dt, "the control period dt")

    @property
    def resolution(self) -> float:
        """Angle per count (rad); 0 for an ideal encoder."""
        return 2.0 * math.pi / self.counts_per_rev if self.counts_per_rev else 0.0

    @classmethod
    def ideal(cls) -> EncoderParams:
        return cls(counts_per_rev=0)


class Encoders:
    """``step(q_true) -> (q_meas, qd_hat)`` for n joints, once per control period ``dt``.

    The block owns the arrays of odv.sim.kernels.encoders_step, ``P`` and ``S``; :meth:`step`
    calls the kernel, which the compiled plant (odv.sim.loop) runs on the same arrays.
    """

    def __init__(self, params: EncoderParams, dt: float, n: int = 3) -> None:
        self.params = params
        self.dt = val.positive("dt", dt, "s")
        params.check_rate(self.dt)
        self.n = n
        P = self.P = np.zeros(K.EP_SIZE)
        P[K.EP_N], P[K.EP_DT], P[K.EP_RES] = n, self.dt, params.resolution
        P[K.EP_ALPHA_BETA] = float(params.velocity == "alpha_beta")
        P[K.EP_ALPHA], P[K.EP_BETA] = params.alpha, params.beta
        if params.velocity == "difference" and params.filter_cutoff_hz > 0.0:
            # first-order low-pass w_c / (s + w_c), Tustin (s = 2/dt (z - 1)/(z + 1)):
            # (b0 + b1 z^-1) / (1 + a1 z^-1) with b0 = b1 = w_c dt / (2 + w_c dt),
            # a1 = (w_c dt - 2) / (w_c dt + 2)
            x = 2.0 * math.pi * params.filter_cutoff_hz * self.dt
            b = x / (2.0 + x)
            P[K.EP_LP], P[K.EP_LP_B0], P[K.EP_LP_B1] = 1.0, b, b
            P[K.EP_LP_A1] = (x - 2.0) / (x + 2.0)
        oq, ov, *_, size = K.es_blocks(n)
        self.S = np.zeros(size)
        self._q, self._qd = self.S[oq:oq + n], self.S[ov:ov + n]
        self.reset()

    @property
    def q(self) -> Array:
        """The last readings (rad), a view into ``S``."""
        return self._q

    @property
    def qd(self) -> Array:
        """The last velocity estimate (rad/s), a view into ``S``."""
        return self._qd

    def quantise(self, q: ArrayLike) -> Array:
        """Encoder reading of q (rad): floor to whole counts (an incremental encoder)."""
        a = np.asarray(q, dtype=np.float64)
        flat = np.ascontiguousarray(a).reshape(-1)
        out = np.empty_like(flat)
        K.encoders_quantise(self.P, flat, out)
        return out.reshape(a.shape)

    def reset(self, q0: ArrayLike | None = None) -> None:
        """Start at rest at ``q0`` (rad; default: at the first reading): no velocity
        transient."""
        self.S[:] = 0.0
        self.S[K.ES_FIRST] = 1.0  # the next reading starts the estimator at rest
        if q0 is not None:
            self.step(q0)  # that reading: q0 (the velocity estimate stays 0)

    def step(self, q_true: ArrayLike) -> tuple[Array, Array]:
        """Quantised positions (rad) and the velocity estimate (rad/s), as new arrays."""
        q = np.ascontiguousarray(q_true, dtype=np.float64).reshape(self.n)
        K.encoders_step(self.P, self.S, q, 0)
        return self.q.copy(), self.qd.copy()
