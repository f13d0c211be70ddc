"""A sweep's results on disk: a Parquet dataset that grows as points finish.

``OUT/points/part-*.parquet`` holds one row per finished point (columns in docs/sweeps.md);
each part is written to a hidden temporary file and renamed, so a killed sweep leaves only
whole parts, and readers (pyarrow, pandas, polars, DuckDB) see the directory as one table.
``OUT/sweep.json`` records the spec it belongs to: a sweep resumed into the same directory
must have the same base scenario, fixed settings, parameter keys and metrics.
"""

from __future__ import annotations

import json
import os
import time
from pathlib import Path
from typing import Any

from odv import __version__
from odv.config import write_atomic
from odv.errors import ParameterError
from odv.sweep.metrics import METRICS, OUTCOME_COLUMNS
from odv.sweep.spec import SweepSpec

_TYPES = ("int", "float", "str", "bool", "floats")


def require_pyarrow() -> None:
    """A clear error, before any run, when the sweep extra is not installed."""
    import importlib.util

    if importlib.util.find_spec("pyarrow") is None:
        raise ParameterError("odv sweep", "writes Parquet with pyarrow: pip install "
                             "'odv[sweep]'")


def _arrow_type(kind: str):
    import pyarrow as pa

    return {"int": pa.int64(), "float": pa.float64(), "str": pa.string(), "bool": pa.bool_(),
            "floats": pa.list_(pa.float64())}[kind]


def columns(spec: SweepSpec) -> list[tuple[str, str, str]]:
    """(name, type, unit) of every column, in order: identity, parameters, outcome, metrics,
    provenance."""
    oc = OUTCOME_COLUMNS
    head = [(k, *oc[k]) for k in ("point_id", "point_index")]
    params = [(p.key, p.kind, p.unit) for p in spec.parameters]
    outcome = [(k, *oc[k]) for k in ("outcome", "reason", "divergence_time_s", "onset_s",
                                     "conclusive", "error")]
    metrics = [(m, *METRICS[m]) for m in spec.metrics]
    tail = [(k, *oc[k]) for k in ("seed", "odv_version", "elapsed_s")]
    return head + params + outcome + metrics + tail


def schema(spec: SweepSpec):
    import pyarrow as pa

    return pa.schema([pa.field(name, _arrow_type(kind), metadata={"unit": unit} if unit
                               else None) for name, kind, unit in columns(spec)],
                     metadata={"odv.sweep": spec.name})


class Store:
    """The dataset of one sweep in ``out``; :meth:`append` writes rows as one new part."""

    def __init__(self, out: Path, spec: SweepSpec) -> None:
        self.out, self.spec = out, spec
        self.parts = out / "points"
        self.schema = schema(spec)
        self._n = 0

    @classmethod
    def open(cls, out: str | Path, spec: SweepSpec) -> Store:
        """The store in ``out``, new or to resume (refused if it holds another spec); nothing
        is written until :meth:`create`."""
        require_pyarrow()
        store = cls(Path(out), spec)
        meta = store.out / "sweep.json"
        fp = spec.fingerprint()
        for path, kind, ok in ((meta, "file", Path.is_file), (store.parts, "directory",
                                                              Path.is_dir)):
            if path.exists() and not ok(path):
                raise ParameterError("--out", f"{path} is not a {kind}; choose another "
                                     "directory", str(out))
        if meta.is_file():
            try:
                old = json.loads(meta.read_text())
            except (OSError, ValueError):
                old = {}
            if old.get("fingerprint") != fp:
                raise ParameterError("--out", f"{out} holds the results of another sweep (base "
                                     "scenario, set, seed, parameter keys or metrics differ); "
                                     "choose another directory")
        elif store.parts.exists() and any(store.parts.iterdir()):
            raise ParameterError("--out", f"{out} holds results without a sweep.json; choose "
                                 "another directory")
        return store

    def create(self) -> None:
        """The dataset's folder and sweep.json (the spec, its fingerprint, the columns)."""
        spec = self.spec
        self.parts.mkdir(parents=True, exist_ok=True)
        write_atomic(self.out / "sweep.json", json.dumps({
            "sweep": spec.name, "spec": spec.source, "fingerprint": spec.fingerprint(),
            "scenario": spec.scenario, "set": list(spec.set), "seed": spec.seed,
            "points": spec.n_points, "odv_version": __version__,
            "columns": [{"name": n, "type": k, "unit": u} for n, k, u in columns(spec)],
        }, indent=2) + "\n")

    def done_ids(self) -> set[str]:
        """The ids of the points already in the dataset."""
        if not any(self.parts.glob("part-*.parquet")):
            return set()
        return set(self.read(["point_id"]).column("point_id").to_pylist())

    def append(self, rows: list[dict[str, Any]]) -> None:
        """Write ``rows`` as one new part, atomically (temporary file, then rename)."""
        if not rows:
            return
        import pyarrow as pa
        import pyarrow.parquet as pq

        table = pa.Table.from_pylist(rows, schema=self.schema)
        self._n += 1
        name = f"part-{time.time_ns():020d}-{os.getpid()}-{self._n:06d}.parquet"
        tmp = self.parts / f".{name}.tmp"
        try:
            pq.write_table(table, tmp)
            os.replace(tmp, self.parts / name)
        except BaseException:
            tmp.unlink(missing_ok=True)
            raise

    def read(self, columns: list[str] | None = None):
        """The dataset as one pyarrow Table, in the spec's point order."""
        return read_points(self.out, columns, self.schema)


def read_points(out: str | Path, columns: list[str] | None = None, schema=None):
    """A sweep's results (``OUT`` or ``OUT/points``) as one pyarrow Table in point order."""
    import pyarrow.dataset as ds

    p = Path(out)
    parts = p / "points" if (p / "points").is_dir() else p
    if not parts.is_dir() or not any(parts.glob("part-*.parquet")):
        raise ParameterError(str(out), "holds no sweep results (no points/part-*.parquet)")
    import pyarrow as pa

    try:
        table = ds.dataset(parts, format="parquet", schema=schema).to_table(columns=columns)
    except (pa.ArrowException, OSError) as err:  # a part damaged or from elsewhere
        why = " ".join(str(err).split())
        raise ParameterError(str(parts), f"holds a part that cannot be read as this sweep's "
                             f"rows ({why[:200]}); move it away") from None
    if "point_index" in table.column_names:
        table = table.sort_by("point_index")
    return table
