"""The 1-DOF loops in discrete time, with a delay on the force measurement (beyond the paper).

Discretisation at the control period dt (choices argued in ``docs/one_dof_analysis.md``):

- P: zero-order hold (``ct.sample_system(..., 'zoh')``): the exact model of a plant driven by a
  DAC/motor amplifier holding f_m over each period.
- C: Tustin with prewarping at the crossover w_c, so that C keeps its gain and phase lead
  exactly where the phase margin is set.
- Q and Q m s^2 (the DOB's acceleration branch): Tustin. It preserves the unit DC gain of Q and
  maps both branches onto the same denominator, so the DOB stays one 2-state filter; m s^2 Q is
  biproper, which Tustin keeps causal without a pure differentiator.
- V: zero-order hold: the VIM is an ODE that the controller integrates with its input f_a_hat
  held over the period; ZOH is its exact solution.
- Delay: f_m_meas[k] = f_m[k - 1 - N], i.e. D(z) = z^-(1+N) with N = ``delay_samples``. The
  one sample is unavoidable: f_m[k] is computed at instant k from x[k] and f_m_meas[k], so the
  sensor read at k can only see the force held over the previous period (and with it the DOB
  with compensation would be an algebraic loop). N counts the F/T sensor's and its signal
  processing's extra delay. Position is read without delay; f_m[k] depends on x[k] directly.
"""

from __future__ import annotations

import math

import control as ct

from odv.analysis.one_dof import (
    Blocks,
    OneDofParams,
    Result,
    analyze_blocks,
    continuous_blocks,
    design_lead_lag,
)


def delay_tf(n: int, dt: float) -> ct.TransferFunction:
    """z^-n as a discrete transfer function (n states)."""
    return ct.tf([1.0], [1.0] + [0.0] * n, dt)


def sampled_blocks(params: OneDofParams, delay_samples: int | None = None) -> Blocks:
    n = params.delay_samples if delay_samples is None else int(delay_samples)
    dt = params.dt
    cb = continuous_blocks(params)
    w_c = 2.0 * math.pi * params.crossover_hz
    design_lead_lag(params)  # validated already; kept for symmetry with the continuous design
    return Blocks(
        P=ct.sample_system(cb.P, dt, "zoh"),
        C=ct.sample_system(cb.C, dt, "tustin", prewarp_frequency=w_c),
        V=ct.sample_system(cb.V, dt, "zoh"),
        Q=ct.sample_system(cb.Q, dt, "tustin"),
        Qa=ct.sample_system(cb.Qa, dt, "tustin"),
        D=delay_tf(n + 1, dt),
        dt=dt,
    )


def analyze_sampled(params: OneDofParams, delay_samples: int | None = None) -> Result:
    """Discrete-time analysis at ``params.dt`` with ``params.delay_samples`` (or the given)
    samples of delay on the force measurement."""
    import dataclasses

    if delay_samples is not None:
        params = dataclasses.replace(params, delay_samples=delay_samples)
    return analyze_blocks(params, sampled_blocks(params))
