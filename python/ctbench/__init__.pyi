"""Type stubs of the ctbench package (python/ctbench/__init__.py)."""

import os
from typing import Any, Mapping

import numpy as np
import pandas
from numpy.typing import ArrayLike, NDArray

from ._ctbench import Error as Error, __version__ as __version__
from ._ctbench import Segment as _Segment

Array = NDArray[np.float64]

class Robot:
    def __init__(self, name: str | os.PathLike, base: str | None = None,
                 locked: Mapping[str, float] | None = None) -> None: ...
    name: str
    base: str
    nq: int
    nv: int
    nu: int
    total_mass: float
    joint_names: list[str]
    actuated_joint_names: list[str]
    frame_names: list[str]
    @property
    def limits(self) -> dict[str, Array]: ...
    def frame_placement(self, frame: str, q: ArrayLike) -> tuple[Array, Array]: ...
    def frame_jacobian(self, frame: str, q: ArrayLike) -> Array: ...
    def rnea(self, q: ArrayLike, qd: ArrayLike, qdd: ArrayLike) -> Array: ...
    def mass_matrix(self, q: ArrayLike) -> Array: ...
    def center_of_mass(self, q: ArrayLike) -> Array: ...

class Solution:
    status: str
    converged: bool
    message: str
    cost: float
    iterations: int
    solve_time: float
    constraint_violation: float
    velocity_residual: float
    dt: float
    knots: int
    joint_names: list[str]
    verify: dict[str, Any]
    t: Array
    q: Array
    qd: Array
    u: Array
    f: Array
    y: Array
    target: Array

class Segment(_Segment):
    def __new__(cls, experiment: str | os.PathLike | Mapping[str, Any], overrides: Mapping[str, Any] | None = None,
                **settings: Any) -> Segment: ...
    @property
    def robot(self) -> Robot: ...  # type: ignore[override]
    @property
    def start(self) -> Array: ...  # type: ignore[override]
    @property
    def target(self) -> Array: ...  # type: ignore[override]
    def output(self, q: ArrayLike) -> Array: ...  # type: ignore[override]
    @property
    def experiment(self) -> dict[str, Any]: ...
    @property
    def settings(self) -> dict[str, Any]: ...
    def solve(self, start: ArrayLike | None = None, target: ArrayLike | None = None,  # type: ignore[override]
              warm_start: Solution | None = None, shift: int = 0, barrier: float | None = None,
              bound_push: float | None = None, anchor_contacts: bool = False) -> Solution: ...

def run(experiment: str | os.PathLike | Mapping[str, Any], out: str | os.PathLike,
        overrides: Mapping[str, Any] | None = None, jobs: int = 1) -> list[str]: ...
def read_stages(out: str | os.PathLike, experiment: str) -> pandas.DataFrame: ...
def read_trajectory(run_dir: str | os.PathLike) -> pandas.DataFrame: ...
def read_record(run_dir: str | os.PathLike) -> dict[str, Any]: ...
