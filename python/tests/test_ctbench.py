"""The Python package against the command line (issue 22).

    CTBENCH_BIN=target/release/ctbench .venv/bin/python -m pytest python/tests -q

CTBENCH_BIN is the CLI the bindings are compared with (default: target/release/ctbench).
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import threading
import time

import numpy as np
import pandas as pd
import pytest

import ctbench

REPO = os.path.abspath(os.path.join(os.path.dirname(__file__), "..", ".."))
SEGMENT = os.path.join(REPO, "experiments", "ci", "draco_segment.yaml")
CLI = os.environ.get("CTBENCH_BIN", os.path.join(REPO, "target", "release", "ctbench"))


def cli(*args, check=True):
    return subprocess.run([CLI, *args], cwd=REPO, capture_output=True, text=True, check=check)


@pytest.fixture(scope="module")
def cli_segment(tmp_path_factory):
    """The CLI's run of the CI Draco segment: (its trajectory table, its nlp counters)."""
    out = tmp_path_factory.mktemp("cli")
    cli("run", SEGMENT, "--out", str(out), "--no-progress")
    runs = os.path.join(out, "draco_segment_ci", "runs")
    (run_id,) = os.listdir(runs)
    table = pd.read_parquet(os.path.join(runs, run_id, "trajectory.parquet"))
    with open(os.path.join(runs, run_id, "record.json")) as fh:
        record = json.load(fh)
    (nlp,) = [s for s in record["stages"] if s["stage"] == "nlp"]
    return table, nlp["counters"]


@pytest.fixture(scope="module")
def segment():
    return ctbench.Segment(SEGMENT)


@pytest.fixture(scope="module")
def solution(segment):
    return segment.solve()


def test_version():
    assert isinstance(ctbench.__version__, str) and ctbench.__version__.count(".") == 2


def test_the_bindings_agree_with_the_cli_to_the_last_digit(cli_segment, solution):
    table, counters = cli_segment
    assert solution.status == "converged"
    assert solution.cost == counters["segment_cost"]
    assert solution.iterations == counters["segment_iterations"]
    rows = table[table["plan"] == "segment"].sort_values("knot")
    names = solution.joint_names
    for field, ours in (("q", solution.q), ("qd", solution.qd)):
        theirs = rows[[f"{field}.{j}" for j in names]].to_numpy(float)
        assert np.array_equal(ours, theirs), f"{field}: max diff {np.abs(ours - theirs).max()}"
    u_cols = [c for c in table.columns if c.startswith("u.")]
    f_cols = sorted((c for c in table.columns if c.startswith("f.")), key=lambda c: int(c[2:]))
    assert np.array_equal(solution.u, rows[u_cols].to_numpy(float), equal_nan=True)
    assert np.array_equal(solution.f, rows[f_cols].to_numpy(float), equal_nan=True)
    assert np.array_equal(solution.t, rows["t"].to_numpy(float))
    v = solution.verify
    assert v["verified"] and v["failures"] == []
    for key in ("defect_max", "phi_max", "cone_max", "cop_edge_min", "torque_use_max", "wrench_jump_max"):
        assert v[key] == counters[f"segment_{key}"], key


def test_a_dict_with_the_yaml_names_poses_the_same_segment(solution):
    import yaml
    with open(SEGMENT) as fh:
        config = yaml.safe_load(fh)
    again = ctbench.Segment(config).solve()
    assert again.cost == solution.cost
    assert np.array_equal(again.q, solution.q)


def test_keyword_settings_and_dotted_overrides_reach_the_problem():
    seg = ctbench.Segment(SEGMENT, {"stages.nlp.trajopt.q_x": 2.0}, knots=15, target_offset=[0.0, 0.02])
    assert seg.knots == 15
    assert seg.settings["q_x"] == 2.0 and seg.experiment["stages"]["nlp"]["trajopt"]["q_x"] == 2.0
    np.testing.assert_allclose(seg.target - seg.output(seg.start[:seg.robot.nq]), [0.0, 0.02], atol=1e-15)
    sol = seg.solve()
    assert sol.status == "converged" and sol.q.shape == (16, 6)


def test_a_malformed_argument_raises_the_clis_message(tmp_path):
    bad = tmp_path / "bad.yaml"
    with open(SEGMENT) as fh:
        bad.write_text(fh.read().replace("knots: 20", "knots: 0"))
    expected = cli("validate", str(bad), check=False).stderr.strip().splitlines()[0]
    assert "knots" in expected
    with pytest.raises(ctbench.Error) as e:
        ctbench.Segment(str(bad))
    assert str(e.value) == expected
    with pytest.raises(ctbench.Error, match="knots: must be >= 1"):
        ctbench.Segment(SEGMENT, knots=0)
    with pytest.raises(ctbench.Error, match=r"unknown field `q_z`"):
        ctbench.Segment(SEGMENT, q_z=1.0)
    with pytest.raises(ValueError, match=r"start: expected 12 values, got 2"):
        ctbench.Segment(SEGMENT).solve(start=[0.0, 1.0])
    with pytest.raises(ctbench.Error, match="no_such_frame"):
        ctbench.Robot("draco_one_leg").frame_jacobian("no_such_frame", np.zeros(6))
    with pytest.raises(ctbench.Error, match="no_such_robot"):
        ctbench.Robot("no_such_robot")


def test_a_warm_start_from_the_optimum_takes_fewer_iterations(segment, solution):
    warm = segment.solve(warm_start=solution, barrier=1e-6, bound_push=1e-8)
    assert warm.status == "converged"
    assert warm.iterations < solution.iterations, (warm.iterations, solution.iterations)
    assert abs(warm.cost - solution.cost) <= 1e-6 * abs(solution.cost)


def test_the_gil_is_released_during_a_solve(segment, solution):
    # Two threads solve two problems (the CI segment, and toward a lower target) at once; each
    # gets what it gets alone.
    other_target = solution.target - np.array([0.0, 0.01])
    alone = segment.solve(target=other_target)
    results = {}

    def solve(name, **kw):
        results[name] = segment.solve(**kw)

    threads = [threading.Thread(target=solve, args=("a",)),
               threading.Thread(target=solve, args=("b",), kwargs={"target": other_target})]
    # A Python thread counts while the main thread solves: with the GIL held for the whole
    # solve it could not run at all.
    counting, count = [True], [0]

    def counter():
        while counting[0]:
            count[0] += 1

    spinner = threading.Thread(target=counter)
    spinner.start()
    for t in threads:
        t.start()
    before = count[0]
    segment.solve()
    during = count[0] - before
    for t in threads:
        t.join()
    counting[0] = False
    spinner.join()
    assert during > 1000, f"the counting thread ran {during} times during a solve"
    assert results["a"].cost == solution.cost and np.array_equal(results["a"].q, solution.q)
    assert results["b"].cost == alone.cost and np.array_equal(results["b"].q, alone.q)


def test_a_shifted_warm_start_and_an_anchored_start_from_a_moving_state(segment, solution):
    # The state 5 knots into the plan: moving, on the contact manifold to the solver's tolerance.
    x = np.concatenate([solution.q[5], solution.qd[5]])
    cold = segment.solve(start=x, anchor_contacts=True)
    warm = segment.solve(start=x, anchor_contacts=True, warm_start=solution, shift=5, barrier=1e-4,
                         bound_push=1e-6)
    assert cold.status == "converged" and warm.status == "converged"
    np.testing.assert_array_equal(warm.q[0], x[:6])
    assert abs(warm.cost - cold.cost) <= 1e-5 * abs(cold.cost)


def test_robot_queries_are_consistent():
    r = ctbench.Robot("draco_one_leg")
    assert (r.nq, r.nv, r.nu) == (6, 6, 3)
    assert r.joint_names[:3] == ["virtual_x", "virtual_z", "virtual_ry"] and r.base == "none"
    assert r.actuated_joint_names == ["bodyPitch", "kneePitch", "anklePitch"]
    assert "foot_sole" in r.frame_names and "body" in r.frame_names
    lim = r.limits
    assert np.all(lim["lower"] <= lim["upper"]) and lim["effort"].shape == (6,)
    rng = np.random.default_rng(0)
    q = np.array([0.352, 0.348, 0.0, -0.95, 2.2, -1.25]) + 0.1 * rng.standard_normal(6)
    # The Jacobian's linear rows are the derivative of the frame's position.
    jac = r.frame_jacobian("foot_sole", q)
    h = 1e-6
    fd = np.column_stack([(r.frame_placement("foot_sole", q + h * e)[1] - r.frame_placement("foot_sole", q - h * e)[1])
                          / (2 * h) for e in np.eye(6)])
    np.testing.assert_allclose(jac[:3], fd, atol=1e-7)
    # RNEA is M qdd + b.
    qd, qdd = rng.standard_normal(6), rng.standard_normal(6)
    np.testing.assert_allclose(r.rnea(q, qd, qdd), r.mass_matrix(q) @ qdd + r.rnea(q, qd, np.zeros(6)), atol=1e-10)
    rot, _ = r.frame_placement("body", q)
    np.testing.assert_allclose(rot @ rot.T, np.eye(3), atol=1e-12)


def test_run_and_read_the_records(tmp_path, cli_segment):
    # Python's own SIGINT handler, whatever this process inherited: a background job of a
    # non-interactive shell (CI) starts with SIGINT ignored, and then Python installs none.
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        check_run_and_records(tmp_path, cli_segment)
    finally:
        signal.signal(signal.SIGINT, previous)


def check_run_and_records(tmp_path, cli_segment):
    dirs = ctbench.run(SEGMENT, tmp_path)
    assert len(dirs) == 1 and os.path.isdir(dirs[0])
    table = ctbench.read_trajectory(dirs[0])
    cli_table, counters = cli_segment
    pd.testing.assert_frame_equal(table, cli_table)
    (nlp,) = [s for s in ctbench.read_record(dirs[0])["stages"] if s["stage"] == "nlp"]
    assert nlp["counters"] == counters
    stages = ctbench.read_stages(tmp_path, "draco_segment_ci")
    assert "nlp" in set(stages["stage"])
    # The sweep's own SIGINT handler is gone again: Ctrl-C interrupts Python as before.
    with pytest.raises(KeyboardInterrupt):
        os.kill(os.getpid(), signal.SIGINT)
        time.sleep(1.0)
