"""ctbench's contact wrench cones in NumPy alone (robots/src/contact.rs, `WrenchCone::local_matrix`),
for every script and venv: the MuJoCo replay and the CasADi peer (through ctbench_models) and the
Crocoddyl peers' test (scripts/peers/test_crocoddyl_contacts.py, in `.venv-crocoddyl`)."""

from __future__ import annotations

import numpy as np


def cone_local_matrix(cone: str, mu: float, half_length: float, half_width: float | None = None) -> np.ndarray:
    """A contact's wrench cone in its own frame, `W_local F <= 0` (robots::contact::WrenchCone::
    local_matrix): eq. 37 for a planar contact (`[f_x, f_z, tau_y]`), the 16-row rectangle cone
    of Caron, Pham and Nakamura for `[f; tau]` (friction pyramid, CoP inside the sole, yaw torque
    bounds)."""
    x = half_length
    if cone == "planar":
        return np.array([[1, -mu, 0], [-1, -mu, 0], [0, -x, 1], [0, -x, -1]], float)
    if cone != "rectangle":
        raise ValueError(f"cone '{cone}' is neither planar nor rectangle")
    y = half_width
    rows = [[1, 0, -mu, 0, 0, 0], [-1, 0, -mu, 0, 0, 0], [0, 1, -mu, 0, 0, 0], [0, -1, -mu, 0, 0, 0],
            [0, 0, -y, 1, 0, 0], [0, 0, -y, -1, 0, 0], [0, 0, -x, 0, 1, 0], [0, 0, -x, 0, -1, 0]]
    g = -mu * (x + y)
    for s1 in (1.0, -1.0):
        for s2 in (1.0, -1.0):
            rows.append([s1 * y, s2 * x, g, -s1 * mu, -s2 * mu, -1.0])
            rows.append([s1 * y, s2 * x, g, s1 * mu, s2 * mu, 1.0])
    return np.array(rows, float)
