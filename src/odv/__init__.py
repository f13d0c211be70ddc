"""odv: object dynamics virtualization.

A robot and a person carry one object together; the robot makes the object feel to the person
like a different, task-friendly object. The data flow of one control cycle is the package map:

    sensor readings -> odv.estimation (operator wrench) -> odv.virtual (reference motion)
                    -> odv.control (joint torques) -> plant (odv.sim: MuJoCo, or a robot)

``odv.robot`` is the robot as a model file; ``odv.cycle`` runs the blocks as one compiled
call. ``odv.spatial``, ``odv.estimation``, ``odv.virtual``, ``odv.control`` and
``odv.analysis`` import without MuJoCo or matplotlib.
"""

import os

__version__ = "0.1.0"

# odv's linear algebra is on 3x3 to 7x7 matrices: OpenBLAS's threads only cost there (scipy's
# expm of a 3x3 matrix took 4 ms with them on a loaded 2-core machine, 0.14 ms without). Takes
# effect when odv is imported before numpy; a value the user set is kept.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")


def _fresh_cache() -> None:
    # numba's cache of a kernel is not invalidated when a kernel it calls, in another file,
    # changes: drop the whole cache when any of odv's sources changed (odv.compiled)
    # and a cache entry numba cannot read or write is compiled again, never an error
    from odv.compiled import ensure_fresh_cache, guard_cache

    ensure_fresh_cache()
    guard_cache()


_fresh_cache()
