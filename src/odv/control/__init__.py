"""Model-following control of the SCARA: nominal model (scara) and tracking law."""

from odv.control.model_following import (
    ControllerParams,
    ControllerStatus,
    ModelFollowingController,
)
from odv.control.scara import PAPER_ROD, ScaraModel, ScaraParams, UnreachableError

__all__ = [
    "PAPER_ROD",
    "ControllerParams",
    "ControllerStatus",
    "ModelFollowingController",
    "ScaraModel",
    "ScaraParams",
    "UnreachableError",
]
