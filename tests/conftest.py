import os

from hypothesis import settings

os.environ.setdefault("MPLBACKEND", "Agg")

# No per-example deadline (a loaded 2-core CI machine must not make a property test flaky);
# in CI the examples are derandomised, so a run is repeatable.
settings.register_profile("default", deadline=None)
settings.register_profile("ci", deadline=None, derandomize=True)
settings.load_profile("ci" if os.environ.get("CI") else "default")
