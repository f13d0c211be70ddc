"""1-DOF stability analysis of the easy and DOB implementations (paper Sec. III-A), its
sampled-time extension with force-sensor delay, and the (m_d/m, delay) stability map.

Imports python-control and scipy only; plotting lives in :mod:`odv.analysis.figures` and imports
matplotlib lazily.
"""

from odv.analysis.one_dof import (
    LOOPS,
    LoopResult,
    OneDofParams,
    Result,
    analyze_continuous,
    design_lead_lag,
)
from odv.analysis.sampled import analyze_sampled
from odv.analysis.stability_map import (
    StabilityMap,
    stability_map,
    stability_map_reference,
)


def write_one_dof_results(out_dir, params=None, points=()):
    """Write figures, tables and the stability map under ``out_dir`` (see odv.analysis.outputs)."""
    from odv.analysis.outputs import write_one_dof_results as _write

    return _write(out_dir, params, points)


__all__ = [
    "LOOPS",
    "LoopResult",
    "OneDofParams",
    "Result",
    "StabilityMap",
    "analyze_continuous",
    "analyze_sampled",
    "design_lead_lag",
    "stability_map",
    "stability_map_reference",
    "write_one_dof_results",
]
