"""ctbench's smooth obstacle rows (algorithms/src/trajopt/obstacles.rs) in NumPy alone, for the
CasADi peer (`.venv`) and the Crocoddyl peers (`.venv-crocoddyl`): one place for the geometry.

A row is `g(y) = (sum_i z_i^p + DELTA)^(1/p) - (1 + DELTA)^(1/p)` with `z = (y - centre) / semi`,
`g >= 0` outside the obstacle. A box of half-sizes `h` is the super-ellipse of semi-axes
`(h + margin) n^(1/p)` (it contains the grown box), a ball of radius `r` the circle `p = 2` of
radius `r + margin`."""

from __future__ import annotations

import numpy as np

DELTA = 1e-12  # the rows' smoothing constant (obstacles.rs)


def super_ellipse(obstacle: dict, rule: dict, ny: int, who: str) -> tuple[np.ndarray, np.ndarray, int]:
    """`(centre, semi, p)` of one obstacle of the problem file under the smoothing `rule`
    (`exponent`, `margin`); `who` names the peer in the error for a wrong dimension."""
    if obstacle["shape"] == "box":
        lo, hi = np.asarray(obstacle["min"], float), np.asarray(obstacle["max"], float)
        if lo.size != ny:
            raise SystemExit(f"{who}: obstacle {obstacle['name']} has dimension {lo.size}, output {ny}")
        p = int(rule["exponent"])
        return 0.5 * (lo + hi), (0.5 * (hi - lo) + rule["margin"]) * lo.size ** (1.0 / p), p
    centre = np.asarray(obstacle["centre"], float)
    return centre, np.full(centre.size, obstacle["radius"] + rule["margin"]), 2


def row_value(y, centre: np.ndarray, semi: np.ndarray, p: int):
    """`g(y)`, for NumPy arrays or CasADi symbols alike."""
    s = DELTA
    for i in range(len(centre)):
        s = s + ((y[i] - centre[i]) / semi[i]) ** p
    return s ** (1.0 / p) - (1.0 + DELTA) ** (1.0 / p)
