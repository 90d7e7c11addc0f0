"""ctbench: contact-constrained trajectory optimisation (Lee, Bakolas and Sentis) from Python.

A thin layer over the Rust crates `robots` and `algorithms` and the harness's experiment files
(the module `ctbench._ctbench`, built with PyO3 and maturin from python/ in the repository):

    import ctbench
    seg = ctbench.Segment("experiments/ci/draco_segment.yaml", knots=15)
    sol = seg.solve()
    print(sol.status, sol.cost, sol.iterations, sol.q.shape, sol.verify["verified"])

- `Robot(name, base=None, locked=None)`: a catalogue robot or a URDF, and its kinematics and
  dynamics (`nq`, `nv`, `joint_names`, `frame_names`, `limits`, `frame_placement`,
  `frame_jacobian`, `rnea`, `mass_matrix`, `center_of_mass`).
- `Segment(experiment, overrides=None, **settings)`: one segment NLP posed exactly as the
  `nlp` stage of `ctbench run` poses it (the same model, contacts, balanced start, target,
  obstacles, margins and settings); `Segment.solve(...)` returns a `Solution` (NumPy arrays,
  status, cost, iterations, time, the verify counters). The solve releases the GIL.
- `run(experiment, out)`: `ctbench run` in-process, returning the run directories;
  `read_stages(out, experiment)` and `read_trajectory(run_dir)` read its records as pandas
  frames (pyarrow).

Errors are `ctbench.Error` (a ValueError) with the message the ctbench command line prints.
"""

from __future__ import annotations

import json
import os
from typing import Any, Mapping

import numpy as np

from . import _ctbench
from ._ctbench import Error, __version__
from ._ctbench import Segment as _Segment
from ._ctbench import run_experiment as _run_experiment

__all__ = ["Error", "Robot", "Segment", "Solution", "run", "read_stages", "read_trajectory", "read_record",
           "__version__"]

# Keyword arguments of `Segment` that are not `stages.nlp.trajopt` settings: top-level
# experiment sections, and the nlp stage's own fields.
_TOP = {"robot", "contacts", "output", "goal", "obstacles", "start", "seeds"}
_NLP = {"target", "target_offset", "backend", "plan"}


def _plain(value: Any) -> Any:
    """NumPy arrays and scalars as JSON values."""
    if hasattr(value, "tolist"):
        return value.tolist()
    if isinstance(value, Mapping):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    return value


def _vec(x) -> list:
    """A vector argument as the list the Rust module takes."""
    return np.asarray(x, dtype=float).reshape(-1).tolist()


class Robot:
    """A robot model: `Robot(name, base=None, locked=None)`.

    `name` is a catalogue name (`draco_one_leg`, `valkyrie`, an example-robot-data robot) or a
    URDF path; `base` is `none`, `planar` or `spatial` (default: the catalogue's); `locked`
    holds joints at fixed positions (a reduced model). Vectors are NumPy arrays in q order.
    """

    __slots__ = ("_native",)

    def __init__(self, name: str, base: str | None = None, locked: Mapping | None = None):
        self._native = _ctbench.Robot(os.fspath(name), base, None if locked is None else dict(locked))

    @classmethod
    def _wrap(cls, native) -> "Robot":
        r = cls.__new__(cls)
        r._native = native
        return r

    name = property(lambda self: self._native.name)
    base = property(lambda self: self._native.base, doc="`none`, `planar` or `spatial`.")
    nq = property(lambda self: self._native.nq)
    nv = property(lambda self: self._native.nv)
    nu = property(lambda self: self._native.nu, doc="The number of actuated joints.")
    total_mass = property(lambda self: self._native.total_mass)
    joint_names = property(lambda self: self._native.joint_names, doc="Joint names in q order.")
    actuated_joint_names = property(lambda self: self._native.actuated_joint_names)
    frame_names = property(lambda self: self._native.frame_names)

    @property
    def limits(self) -> dict:
        """`{"lower", "upper", "velocity", "effort"}`: arrays per joint, in q order."""
        return {k: np.array(v) for k, v in self._native.limits.items()}

    def frame_placement(self, frame: str, q):
        """`(R, p)`: the world rotation (3 x 3) and position of `frame` at `q`."""
        rot, p = self._native.frame_placement(frame, _vec(q))
        return np.array(rot), np.array(p)

    def frame_jacobian(self, frame: str, q) -> np.ndarray:
        """The world-aligned 6 x nv Jacobian of `frame`'s origin at `q` (linear rows first)."""
        return np.array(self._native.frame_jacobian(frame, _vec(q)))

    def rnea(self, q, qd, qdd) -> np.ndarray:
        """Inverse dynamics `M(q) qdd + b(q, qd)` (the recursive Newton-Euler algorithm)."""
        return np.array(self._native.rnea(_vec(q), _vec(qd), _vec(qdd)))

    def mass_matrix(self, q) -> np.ndarray:
        """The joint-space inertia matrix `M(q)` (CRBA)."""
        return np.array(self._native.mass_matrix(_vec(q)))

    def center_of_mass(self, q) -> np.ndarray:
        """The whole-body centre of mass at `q` (world frame)."""
        return np.array(self._native.center_of_mass(_vec(q)))

    def __repr__(self):
        return repr(self._native)


class Solution:
    """A segment's solution: the trajectory as NumPy arrays and the solver's report.

    `status` (`converged`, `infeasible`, `iteration_limit`, `stalled`, `numerical_error`),
    `converged`, `message`, `cost` (eq. 34), `iterations`, `solve_time` (s, setup included),
    `constraint_violation`, `velocity_residual`, `dt`, `knots` (N), `joint_names`; arrays `t`
    (N + 1), `q`, `qd` ((N + 1) x nq), `u`, `f` (the last row is the holding torque and wrench
    with `end: rest`, NaN with `end: free`), `y` (the outputs), `target`; `verify`, the
    counters of `algorithms::trajopt::verify` under the nlp stage's names.
    """

    __slots__ = ("_native",)

    def __init__(self, native):
        self._native = native

    status = property(lambda self: self._native.status)
    converged = property(lambda self: self._native.converged)
    message = property(lambda self: self._native.message)
    cost = property(lambda self: self._native.cost)
    iterations = property(lambda self: self._native.iterations)
    solve_time = property(lambda self: self._native.solve_time)
    constraint_violation = property(lambda self: self._native.constraint_violation)
    velocity_residual = property(lambda self: self._native.velocity_residual)
    dt = property(lambda self: self._native.dt)
    knots = property(lambda self: self._native.knots)
    joint_names = property(lambda self: self._native.joint_names)
    verify = property(lambda self: self._native.verify)
    t = property(lambda self: np.array(self._native.t))
    q = property(lambda self: np.array(self._native.q))
    qd = property(lambda self: np.array(self._native.qd))
    u = property(lambda self: np.array(self._native.u))
    f = property(lambda self: np.array(self._native.f))
    y = property(lambda self: np.array(self._native.y))
    target = property(lambda self: np.array(self._native.target))

    def __repr__(self):
        return repr(self._native)


def _source(experiment: str | os.PathLike | Mapping) -> tuple[str, bool]:
    """(path or JSON text, whether it is text)."""
    if isinstance(experiment, Mapping):
        return json.dumps(_plain(experiment)), True
    if isinstance(experiment, (str, os.PathLike)):
        return os.fspath(experiment), False
    raise Error(f"experiment: expected a path or a dict with the YAML names, got {type(experiment).__name__}")


def _overrides(overrides: Mapping | None, settings: Mapping) -> str:
    """Dotted overrides as JSON: `overrides` as given, and each keyword under its section."""
    out = dict(_plain(dict(overrides or {})))
    for key, value in settings.items():
        if key in _TOP:
            path = key
        elif key in _NLP:
            path = f"stages.nlp.{key}"
        else:
            path = f"stages.nlp.trajopt.{key}"
        out[path] = _plain(value)
    return json.dumps(out)


class Segment(_Segment):
    """One segment NLP, posed as `ctbench run` poses the `nlp` stage's segment plan.

    `experiment` is an experiment file's path or the same YAML as a dict (its names: `robot`,
    `contacts`, `output`, `start`, `stages: {nlp: {target_offset, trajopt: {...}}}`, ...).
    `overrides` maps dotted field paths (`"stages.nlp.trajopt.margins.cop"`,
    `"contacts[0].friction"`) to values. Keyword arguments are shorthands: `robot`, `contacts`,
    `output`, `goal`, `obstacles`, `start` and `seeds` replace those sections; `target`,
    `target_offset` and `backend` are the nlp stage's; every other keyword is a
    `stages.nlp.trajopt` setting (`knots`, `dt`, `q_y`, `end`, `margins`, `nlp`, ...).

    The file is checked as `ctbench validate` checks it (errors name the file, line and field),
    then the `model` and `start` stages run: `start` is the balanced start state,
    `target` the segment's target output, and `robot` the model.
    """

    def __new__(cls, experiment, overrides: Mapping | None = None, **settings):
        source, is_text = _source(experiment)
        return super().__new__(cls, source, is_text, _overrides(overrides, settings))

    @property
    def robot(self) -> Robot:
        """The model (the `model` stage's)."""
        return Robot._wrap(super().robot)

    @property
    def start(self) -> np.ndarray:
        """The start state `[q_0; qd_0]` (the `start` stage's)."""
        return np.array(super().start)

    @property
    def target(self) -> np.ndarray:
        """The segment's target output `y^f`."""
        return np.array(super().target)

    def output(self, q) -> np.ndarray:
        """The output `f_y(q)`."""
        return np.array(super().output(_vec(q)))

    @property
    def experiment(self) -> dict:
        """The resolved experiment (its YAML names)."""
        return json.loads(self.experiment_json)

    @property
    def settings(self) -> dict:
        """`stages.nlp.trajopt` as solved (the terminal tolerance filled in, as the stage does)."""
        return json.loads(self.settings_json)

    def solve(self, start=None, target=None, warm_start: Solution | None = None, shift: int = 0,
              barrier: float | None = None, bound_push: float | None = None,
              anchor_contacts: bool = False) -> Solution:
        """Solves the segment (the GIL is released meanwhile) and returns its `Solution`.

        - `start`: the state `[q; qd]` to start from (default: the balanced start);
        - `target`: the target output (default: the experiment's);
        - `warm_start`: a previous `Solution` whose knots, advanced by `shift`, are the initial
          point (the knots past its end repeat its last one) instead of the cold guess;
        - `barrier`, `bound_push`: the interior point's initial barrier parameter (default 0.1)
          and relative push inside the bounds (default 1e-2); a warm start wants both small;
        - `anchor_contacts`: re-plan the contacts at the frames' poses at `start` and remove
          the contact velocity of `start` (the minimum-norm correction): the start of a
          receding-horizon solve from a measured state.
        A start that fails the start check raises `Error`; a solver that does not converge
        returns its status.
        """
        native = super().solve(start=None if start is None else _vec(start),
                               target=None if target is None else _vec(target),
                               warm_start=None if warm_start is None else warm_start._native,
                               shift=shift, barrier=barrier, bound_push=bound_push,
                               anchor_contacts=anchor_contacts)
        return Solution(native)


def run(experiment, out, overrides: Mapping | None = None, jobs: int = 1) -> list:
    """Runs an experiment (a file's path or a dict) as `ctbench run FILE --out OUT` and returns
    its run directories (`OUT/<experiment>/runs/<run_id>`), each with `record.json`,
    `resolved.yaml`, `recording.mcap` and, with an nlp stage, `trajectory.parquet`."""
    source, is_text = _source(experiment)
    return [str(p) for p in _run_experiment(source, os.fspath(out), is_text,
                                           _overrides(overrides, {}), jobs)]


def read_stages(out, experiment: str):
    """The sweep's stage table `OUT/<experiment>/stages.parquet` as a pandas frame."""
    import pandas as pd
    return pd.read_parquet(os.path.join(os.fspath(out), experiment, "stages.parquet"))


def read_trajectory(run_dir):
    """A run's `trajectory.parquet` (one row per knot of every plan) as a pandas frame."""
    import pandas as pd
    return pd.read_parquet(os.path.join(os.fspath(run_dir), "trajectory.parquet"))


def read_record(run_dir) -> dict:
    """A run's `record.json` (its stages' statuses, counters and metrics)."""
    with open(os.path.join(os.fspath(run_dir), "record.json")) as fh:
        return json.load(fh)
