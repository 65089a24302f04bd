"""Path tracking with feedback, as equality rows (DESIGN eq. 15)."""

from __future__ import annotations

import numpy as np

from controller.kinematics import ChainState
from controller.params import Params
from controller.problem import PathSample


def tracking_rows(state: ChainState, target: PathSample, params: Params) -> tuple[np.ndarray, np.ndarray]:
    """``J ddq = ddr_d - Jdot_dq - beta (J dq - dr_d) - gamma (r - r_d)``.

    Returns:
        (J, b): J (2, n) tip Jacobian [m/rad], b (2,) the right side [m/s^2].
    """
    jac = state.ee_jacobian()
    b = (target.ddr - state.ee_jdot_dq() - params.beta * (jac @ state.dq - target.dr)
         - params.gamma * (state.ee - target.r))
    return jac, b
