"""Handling-wrench estimation (paper Sec. III-B): the DOB of eqs. (13)-(26) and its filters.

``HandlingWrenchObserver(ObserverParams(...), dt)`` with ``reset()``/``step()``; the filters
Q_i and s Q_i (eq. 18) in :mod:`odv.estimation.filters`; synthetic Newton-Euler motions for
tests and examples in :mod:`odv.estimation.rigid_body`. See docs/observer.md.
"""

from odv.estimation.filters import (
    DISCRETISATIONS,
    BiquadBank,
    discretise,
    frequency_response_error,
    q_filter,
    sq_filter,
)
from odv.estimation.observer import (
    METHODS,
    HandlingWrenchObserver,
    ObserverParams,
    ObserverSnapshot,
)

__all__ = [
    "DISCRETISATIONS",
    "METHODS",
    "BiquadBank",
    "HandlingWrenchObserver",
    "ObserverParams",
    "ObserverSnapshot",
    "discretise",
    "frequency_response_error",
    "q_filter",
    "sq_filter",
]
