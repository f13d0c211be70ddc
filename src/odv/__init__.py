"""odv: object dynamics virtualization.

A robot and a person carry one object together; the robot makes the object feel to the person
like a different, task-friendly object. The data flow of one control cycle is the package map:

    sensor readings -> odv.estimation (operator wrench) -> odv.virtual (reference motion)
                    -> odv.control (joint torques) -> plant (odv.sim: MuJoCo)

``odv.spatial``, ``odv.estimation``, ``odv.virtual``, ``odv.control`` and ``odv.analysis``
import without MuJoCo or matplotlib.
"""

__version__ = "0.1.0"
