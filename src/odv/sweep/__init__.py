"""Design-space sweeps: many closed-loop runs of one scenario, on Dask, into Parquet.

A sweep spec (:mod:`odv.sweep.spec`) names a base scenario, the scenario keys to vary and
the metrics to keep; :func:`run_sweep` runs the points that are not yet in the dataset on a
Dask cluster (or serially) and appends one row per point to ``OUT/points/*.parquet``
(:mod:`odv.sweep.store`); :func:`write_maps` draws stability and fidelity over two of the
parameters. ``odv sweep`` is the command; docs/sweeps.md the guide.

Dask and pyarrow are an optional extra: ``pip install 'odv[sweep]'``.
"""

from odv.sweep.engine import Summary, run_sweep, start_sweep
from odv.sweep.spec import SweepSpec, builtin_specs, load_spec
from odv.sweep.store import read_points

__all__ = ["SweepSpec", "Summary", "builtin_specs", "load_spec", "read_points", "run_sweep",
           "start_sweep"]
