"""One control cycle from Python, as a robot driver calls it every 2 ms (see README)."""

import numpy as np

from odv.control import ControllerParams
from odv.cycle import ControlCycle
from odv.estimation import ObserverParams
from odv.virtual import table3_params

cycle = ControlCycle(table3_params("E2"), ObserverParams.paper_rod(), ControllerParams(), dt=0.002)
q = np.array([0.0, 1.2, 0.9])                              # encoders (rad)
F_m_E = np.array([0.0, 0.0, 10.9872, -3.7576, 0.0, 0.0])   # F/T reading at rest (N, N m)
cycle.reset(q, F_m_E)
tau = cycle.step(q, np.zeros(3), F_m_E)                    # joint torques (N m)
print(tau, cycle.F_Ba_B_hat, cycle.x_ref)
