import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # before numpy: as odv sets it (odv/__init__)

from hypothesis import settings  # noqa: E402

os.environ.setdefault("MPLBACKEND", "Agg")

# No per-example deadline (a loaded 2-core CI machine must not make a property test flaky);
# in CI the examples are derandomised, so a run is repeatable.
settings.register_profile("default", deadline=None)
settings.register_profile("ci", deadline=None, derandomize=True)
settings.load_profile("ci" if os.environ.get("CI") else "default")
