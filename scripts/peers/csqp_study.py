#!/usr/bin/env python3
"""The CSQP settings study of issue 26 (docs/src/results/peers.md, "CSQP's stop"): solves the
`segment` plan of a peers problem file with crocoddyl_csqp.py's shooting problem under each of
the given settings of mim-solvers' `SolverCSQP` (or `SolverPROXQP`, `"solver": "SolverPROXQP"`)
and prints, per variant, one JSON line: converged, SQP and last QP iterations, KKT residual,
constraint and gap norms, Crocoddyl's cost, seconds, and where the KKT residual sits (the
largest stationarity entry: node, `x` or `u`, index).

Usage (in .venv-crocoddyl; the problem file is a peers stage's `peers/problem.json`):

    python csqp_study.py PROBLEM.json '[{}, {"eps_abs": 1e-6, "eps_rel": 0.0, "max_qp_iters": 3000}]'

A variant's keys are solver attributes, plus `max_iter` (SQP iterations, default 200) and
`solver`; unset attributes keep crocoddyl_csqp.py's settings.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import crocoddyl  # noqa: F401  (before mim_solvers)
import numpy as np
import pinocchio  # noqa: F401

import mim_solvers  # noqa: E402,I001

sys.path.insert(0, str(Path(__file__).resolve().parent))
from crocoddyl_csqp import MAX_ITER, MAX_QP_ITERS, build  # noqa: E402


def worst_stationarity(solver, problem) -> tuple[float, str]:
    """The largest entry of the Lagrangian's gradient as CSQP's KKT test forms it, and where."""
    datas, lam, y, n = problem.runningDatas, solver.lag_mul, solver.y, problem.T
    worst = (0.0, "")
    for t in range(n + 1):
        d = problem.terminalData if t == n else datas[t]
        parts = {"x": d.Lx - lam[t] + (d.Fx.T @ lam[t + 1] if t < n else 0)}
        if len(y[t]) and t > 0:
            parts["x"] = parts["x"] + d.Gx.T @ y[t]
        if t < n:
            parts["u"] = d.Lu + d.Fu.T @ lam[t + 1] + (d.Gu.T @ y[t] if len(y[t]) else 0)
        for name, g in parts.items():
            m = float(np.abs(g).max())
            if m > worst[0]:
                worst = (m, f"node {t}{' (terminal)' if t == n else ''}, {name}[{int(np.abs(g).argmax())}]")
    return worst


def main() -> None:
    prob = json.loads(Path(sys.argv[1]).read_text())
    plan = next(p for p in prob["problems"] if p["plan"] == "segment")
    for variant in json.loads(sys.argv[2]):
        v = dict(variant)
        sc, problem = build(prob, plan)
        solver = getattr(mim_solvers, v.pop("solver", "SolverCSQP"))(problem)
        solver.termination_tolerance = plan["settings"]["nlp"]["tolerance"]
        solver.max_qp_iters = MAX_QP_ITERS
        solver.use_filter_line_search = True
        solver.with_callbacks = False
        max_iter = v.pop("max_iter", MAX_ITER)
        for key, value in v.items():
            setattr(solver, key, value)
        xs0, us0 = sc.initial_guess(plan)
        t0 = time.perf_counter()
        converged = solver.solve(xs0, us0, max_iter, False)
        seconds = time.perf_counter() - t0
        row = {"variant": variant, "converged": bool(converged), "iterations": int(solver.iter),
               "qp_iters": int(solver.qp_iters), "KKT": float(solver.KKT),
               "constraints": float(solver.constraint_norm), "gaps": float(solver.gap_norm),
               "cost": float(solver.cost), "seconds": round(seconds, 3)}
        if hasattr(solver, "lag_mul"):
            row["worst_stationarity"] = worst_stationarity(solver, problem)
        print(json.dumps(row), flush=True)


if __name__ == "__main__":
    main()
