"""Inspection paths, Eq. 13 planning (sequential and receding horizon), and whole inspections."""

from __future__ import annotations

import json
import logging
import math
import os
import re
import subprocess
import sys

import numpy as np
import pytest

from hrmopt.clearance import ClearanceChecker
from hrmopt.errors import InputError
from hrmopt.inspection import (
    InspectionOptions,
    InspectionPlanner,
    inspect_path,
    inspection_path,
    resample_polyline,
    start_configuration,
)
from hrmopt.cli import main
from hrmopt.robot import HRM
from hrmopt.motion.trajectory import Trajectory

CASES = [(p, k) for p in ("pipe1", "pipe2") for k in ("circle", "triangle")]


@pytest.fixture(scope="module")
def results(robot, pipes):
    """The four inspections of the issue, QP controller, default options."""
    return {(p, k): inspect_path(robot, pipes[p], k, 0.65) for p, k in CASES}


# ------------------------------------------------------------------ paths
@pytest.mark.parametrize("pipe_name", ["pipe1", "pipe2"])
def test_circle_lies_in_the_cross_section(pipes, pipe_name):
    pipe = pipes[pipe_name]
    path = inspection_path(pipe, "circle", 0.65, radius_m=0.05, spacing_m=0.005)
    ring = path.points[path.indices("inspect")]
    c, f = pipe.point(0.65), pipe.frame(0.65)
    assert np.allclose(np.linalg.norm(ring - c, axis=1), 0.05, atol=1e-12)
    assert np.max(np.abs((ring - c) @ f[:, 0])) < 1e-12  # in the plane normal to the tangent
    assert np.allclose(ring[0], ring[-1])  # closed
    assert np.max(np.linalg.norm(np.diff(path.points, axis=0), axis=1)) <= 0.005 + 1e-12
    assert path.phase[0] == "approach" and path.phase[-1] == "return"
    assert np.allclose(path.points[-1], c) and np.allclose(path.start, c)
    assert len(ring) == math.ceil(2 * math.pi * 0.05 / 0.005) + 1


def test_triangle_is_equilateral_and_centred(pipes):
    pipe = pipes["pipe1"]
    path = inspection_path(pipe, "triangle", 0.65, side_m=0.10)
    nb = path.offsets_nb_m[path.indices("inspect")]
    corners = nb[np.linalg.norm(nb, axis=1) > 0.1 / math.sqrt(3) - 1e-12]
    assert len(corners) == 4  # three corners, the first repeated at the end
    sides = np.linalg.norm(np.diff(corners, axis=0), axis=1)
    assert np.allclose(sides, 0.10, atol=1e-12)
    assert np.allclose(corners[:3].mean(axis=0), 0.0, atol=1e-12)
    assert np.max(np.linalg.norm(np.diff(path.points, axis=0), axis=1)) <= 0.005 + 1e-12


def test_resample_keeps_corners_and_spacing():
    pts = np.array([[0.0, 0, 0], [0.012, 0, 0], [0.012, 0.003, 0]])
    out = resample_polyline(pts, 0.005)
    assert out.shape == (5, 3)  # 3 pieces on the first edge, 1 on the second
    assert any(np.allclose(p, pts[1]) for p in out)
    assert np.max(np.linalg.norm(np.diff(out, axis=0), axis=1)) <= 0.005


def test_polyline_path_in_world_points(pipes):
    pipe = pipes["pipe1"]
    a, b = pipe.cross_section_point(0.65, (0.0, 0.02)), pipe.cross_section_point(0.65, (0.03, -0.01))
    path = inspection_path(pipe, [a, b])
    assert path.name == "polyline" and np.allclose(path.points[0], a) and np.allclose(path.points[-1], b)
    assert np.allclose(path.start, a)


@pytest.mark.parametrize(
    "kwargs, field",
    [
        ({"path": "square"}, "path"),
        ({"path": "circle", "radius_m": 0.0}, "radius_m"),
        ({"path": "circle", "radius_m": -0.01}, "radius_m"),
        ({"path": "circle", "radius_m": 0.08}, "radius_m"),  # beyond R - d_safe = 0.07
        ({"path": "circle", "radius_m": float("nan")}, "radius_m"),
        ({"path": "triangle", "side_m": 0.13}, "side_m"),  # circumradius 0.075 > 0.07
        ({"path": "circle", "s": float("nan")}, "s"),
        ({"path": "circle", "s": 5.0}, "s"),
        ({"path": "circle", "spacing_m": 0.0}, "spacing_m"),
        ({"path": [[0.45, 0.3, 0.0], [float("nan"), 0.3, 0.0]]}, "path"),
        ({"path": [[0.45, 0.3, 0.0], [0.45, 0.3, 0.09]]}, "path[1]"),  # too close to the wall
        ({"path": [[0.45, 0.3, 0.0]]}, "path"),
    ],
)
def test_bad_paths_raise_input_error_naming_the_field(pipes, kwargs, field):
    with pytest.raises(InputError) as info:
        inspection_path(pipes["pipe1"], **kwargs)
    assert info.value.field == field


# --------------------------------------------------------------- planning
@pytest.mark.parametrize("pipe_name, kind", CASES)
def test_plan_meets_eq13_constraints(results, pipe_name, kind):
    plan = results[(pipe_name, kind)].plan
    assert plan.success, plan.status
    assert plan.tip_error_m.max() <= 1e-6
    assert plan.min_clearance_m.min() >= 0.0  # Coal, every waypoint
    assert plan.joint_change_rad.max() <= InspectionOptions().max_change_rad + 1e-9
    lo, hi = HRM.default().q_lower, HRM.default().q_upper
    assert np.all(plan.q >= lo - 1e-9) and np.all(plan.q <= hi + 1e-9)
    assert np.max(np.abs(plan.q[:, 0] - plan.q_start[0])) <= InspectionOptions().rail_travel_m + 1e-9


def test_joint_change_bound_is_enforced_and_changes_the_plan(robot, pipes, results):
    pipe = pipes["pipe1"]
    path = inspection_path(pipe, "circle")
    base = results[("pipe1", "circle")].plan
    assert base.joint_change_rad.max() > 0.03
    tight = InspectionPlanner(robot, pipe, max_change_rad=0.03).plan(path, base.q_start)
    assert tight.success, tight.status
    assert tight.joint_change_rad.max() <= 0.03 + 1e-9
    assert not np.allclose(tight.q, base.q, atol=1e-6)


def test_paper_objective_moves_the_joints_less(robot, pipes, results):
    """Eq. 13 as written (sum |theta| + sum |dtheta|, slack form) vs the squared default."""
    pipe = pipes["pipe1"]
    path = inspection_path(pipe, "circle")
    smooth = results[("pipe1", "circle")].plan
    paper = InspectionPlanner(robot, pipe, objective="paper").plan(path, smooth.q_start)
    assert paper.success, paper.status
    assert paper.objective == "paper" and smooth.objective == "smooth"
    assert paper.tip_error_m.max() <= 1e-6 and paper.min_clearance_m.min() >= 0.0
    assert paper.joint_change_rad.max() <= InspectionOptions().max_change_rad + 1e-9
    assert paper.joint_motion_rad < 0.8 * smooth.joint_motion_rad


def test_fixed_rail_fails_cleanly_where_the_circle_is_out_of_reach(robot, pipes, results):
    """With the rail fixed at the insertion position the outer half of the circle is infeasible."""
    pipe = pipes["pipe1"]
    path = inspection_path(pipe, "circle")
    plan = InspectionPlanner(robot, pipe, rail_travel_m=0.0).plan(path, results[("pipe1", "circle")].plan.q_start)
    assert not plan.success
    assert 0 < plan.failed_index < path.n_waypoints and "waypoint" in plan.status
    assert np.all(plan.q[:, 0] == plan.q_start[0])


def test_horizon_nlp_matches_the_core_planner(robot, pipes):
    """Same constraint set, same optimum: our Eq. 13 NLP vs ConfigurationPlanner.solve (smooth objective)."""
    pipe = pipes["pipe2"]
    path = inspection_path(pipe, "triangle")
    q0 = start_configuration(robot, pipe, path.start)
    few = path.points[:6]
    ours = InspectionPlanner(robot, pipe, objective="smooth").plan(few, q0)
    core = InspectionPlanner(robot, pipe, objective="smooth", solver="planner").plan(few, q0)
    assert ours.success and core.success
    assert np.max(np.abs(ours.q - core.q)) < 1e-5


def test_sqp_matches_ipopt_on_the_same_nlp(robot, pipes, results):
    pipe = pipes["pipe2"]
    path = inspection_path(pipe, "circle")
    sqp = results[("pipe2", "circle")].plan
    assert sqp.solver == "sqp" and sqp.fallbacks <= 2
    ipopt = InspectionPlanner(robot, pipe, solver="ipopt").plan(path, sqp.q_start)
    assert ipopt.success and ipopt.solver == "ipopt"
    assert np.max(np.abs(sqp.q - ipopt.q)) < 1e-6


def test_compile_falls_back_to_the_virtual_machine(tmp_path, monkeypatch):
    import casadi as ca

    from hrmopt.codegen import compiled_function

    x = ca.SX.sym("x", 2)
    fn = ca.Function("hrmopt_test_fn", [x], [ca.sumsqr(x)])
    monkeypatch.setenv("HRMOPT_CACHE", str(tmp_path))
    monkeypatch.setenv("CC", str(tmp_path / "no-such-compiler"))
    assert compiled_function(fn) is fn
    monkeypatch.delenv("CC")
    fast = compiled_function(fn)
    assert fast is not fn and float(fast([3.0, 4.0])) == 25.0
    assert any(p.suffix == ".so" for p in tmp_path.iterdir())


@pytest.mark.slow
def test_first_use_with_an_empty_cache_matches_the_compiled_plan(robot, pipes, tmp_path, monkeypatch):
    """The first inspection on an empty cache runs on the interpreted SQP function while its C library
    compiles in the background; the compiled function then plans the same configurations to 1e-7 rad
    (the SQP's step tolerance; two interpreted plans differ by up to 2e-8 rad through ProxQP's warm start)."""
    import hrmopt.codegen as codegen

    monkeypatch.setenv("HRMOPT_CACHE", str(tmp_path))
    monkeypatch.setattr(codegen, "_BUILDS", {})
    pipe = pipes["pipe2"]
    first = inspect_path(robot, pipe, "circle")
    assert first.success and first.plan.solver == "sqp"
    planner = InspectionPlanner(robot, pipe)  # shares this process's build of the same library
    assert planner.wait_compiled(timeout_s=900)
    plan = planner.plan(first.path, first.plan.q_start)
    assert plan.success and plan.compiled
    assert np.max(np.abs(plan.q - first.plan.q)) < 1e-7


def test_inspection_without_a_compiler_runs_interpreted(robot, pipes, tmp_path, monkeypatch, caplog):
    import hrmopt.inspection.planner as inspection

    monkeypatch.setenv("HRMOPT_CACHE", str(tmp_path))
    monkeypatch.setenv("CC", str(tmp_path / "no-such-compiler"))
    monkeypatch.setattr(inspection, "PROGRESS_PERIOD_S", 0.0)  # every waypoint reports progress
    pipe = pipes["pipe1"]
    path = inspection_path(pipe, "circle")
    with caplog.at_level(logging.INFO, logger="hrmopt"):
        planner = InspectionPlanner(robot, pipe)
        assert not planner.wait_compiled(timeout_s=120)
        plan = planner.plan(path.points[:8], start_configuration(robot, pipe, path.start))
    assert plan.success and plan.solver == "sqp" and not plan.compiled
    assert "compiling waypoint_sqp failed" in caplog.text and "keeping the interpreted function" in caplog.text
    assert "planning: waypoint 8/8" in caplog.text


def test_cli_announces_the_background_compile_on_stderr(tmp_path):
    env = {**os.environ, "HRMOPT_CACHE": str(tmp_path), "CC": "false"}  # a compiler that fails at once
    res = subprocess.run([sys.executable, "-m", "hrmopt.cli", "inspect", "--pipe", "pipe1"], env=env,
                         capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stderr
    assert "hrmopt.codegen: compiling waypoint_sqp to C in the background" in res.stderr
    assert "status         : ok" in res.stdout


def test_receding_horizon_plan(robot, pipes, results):
    pipe = pipes["pipe1"]
    path = inspection_path(pipe, "triangle")
    seq = results[("pipe1", "triangle")].plan
    rh = InspectionPlanner(robot, pipe, scheme="receding", horizon=3).plan(path, seq.q_start)
    assert rh.success, rh.status
    assert rh.horizon == 3 and rh.scheme == "receding"
    assert rh.tip_error_m.max() <= 1e-6 and rh.min_clearance_m.min() >= 0.0
    assert rh.joint_change_rad.max() <= InspectionOptions().max_change_rad + 1e-9
    # Looking ahead changes the configurations but not the scale of the motion.
    assert not np.allclose(rh.q, seq.q, atol=1e-6)
    assert 0.8 < rh.joint_motion_rad / seq.joint_motion_rad < 1.2


@pytest.mark.parametrize("kwargs, field", [({"scheme": "mpc"}, "scheme"), ({"horizon": 0}, "horizon"),
                                           ({"max_change_rad": 0.0}, "max_change_rad"),
                                           ({"rail_travel_m": float("nan")}, "rail_travel_m"),
                                           ({"scheme": "receding", "solver": "planner"}, "solver"),
                                           ({"objective": "paper", "solver": "sqp"}, "solver")])
def test_bad_planning_options(robot, pipes, kwargs, field):
    with pytest.raises(InputError) as info:
        InspectionPlanner(robot, pipes["pipe1"], **kwargs)
    assert info.value.field == field


# ----------------------------------------------------------- whole inspection
@pytest.mark.parametrize("pipe_name, kind", CASES)
def test_inspection_done_criteria(robot, pipes, results, pipe_name, kind):
    r = results[(pipe_name, kind)]
    assert r.success, r.error
    assert r.waypoint_error_m.shape == (r.path.n_waypoints,)
    assert r.waypoint_error_max_m <= 1e-4  # every waypoint reached
    assert r.tracking_error_max_m < 2e-3  # continuous tracking error of the QP controller
    assert r.step_clearance_min_m >= 0.0  # tracker's bound: every link, every control step
    assert r.min_clearance_m >= 0.0  # Coal verification of the executed trajectory
    # Independent Coal check of every link on a seeded random subset of control steps.
    checker = ClearanceChecker(robot, pipes[pipe_name])
    rng = np.random.default_rng(7)
    idx = rng.choice(r.executed.n_samples, size=60, replace=False)
    assert min(checker(r.executed.q[i]).min_m for i in idx) >= 0.0


def test_near_the_wall_the_dampers_act_and_clearance_holds(robot, pipes):
    """At s = 0.45 m in pipe1 (the bend) links pass within the damper's influence distance."""
    qp = inspect_path(robot, pipes["pipe1"], "circle", 0.45)
    assert qp.success, qp.error
    assert qp.min_clearance_m < 0.006  # really near the wall
    assert qp.min_clearance_m >= 0.0 and qp.step_clearance_min_m >= 0.0
    assert qp.waypoint_error_max_m <= 1e-4 and qp.tracking_error_max_m < 2e-3


def test_executed_trajectory_phases_and_tip_path(robot, results):
    r = results[("pipe1", "circle")]
    traj = r.executed
    assert isinstance(traj, Trajectory)
    assert {"approach", "inspect", "return"} == set(traj.phase)
    assert np.allclose(np.diff(traj.t_s), 0.005)
    ins = np.array(traj.phase) == "inspect"
    ring = r.path.cross_section(r.executed_tip_path[ins])
    # The executed tip during "inspect" stays on the 5 cm circle (within the tracking error).
    assert np.max(np.abs(np.linalg.norm(ring, axis=1) - 0.05)) < 2e-3
    # Executed tip recomputed by forward kinematics matches the recorded tip.
    k = np.flatnonzero(ins)[len(np.flatnonzero(ins)) // 2]
    assert np.allclose(robot.tip_position(traj.q[k]), r.executed_tip_path[k], atol=1e-12)


def test_result_json_round_trip(results):
    r = results[("pipe2", "triangle")]
    d = json.loads(r.to_json())
    assert d["success"] is True and d["path"] == "triangle" and d["pipe"] == "pipe2"
    assert d["waypoint_error_max_m"] == pytest.approx(r.waypoint_error_max_m)
    assert len(d["waypoints"]) == r.path.n_waypoints == len(d["planned"]["q"])
    back = Trajectory.from_dict(d["trajectory"])
    assert back.n_samples == r.executed.n_samples and back.phase == r.executed.phase


def test_pinv_controller_runs_the_same_inspection(robot, pipes, results):
    r = inspect_path(robot, pipes["pipe1"], "triangle", 0.65, controller="pinv")
    assert r.success, r.error
    assert r.controller == "pinv" and r.executed.meta["controller"] == "pinv"
    assert r.waypoint_error_max_m <= 1e-4 and r.min_clearance_m >= 0.0


def test_plot_and_cli(tmp_path, capsys):
    png, js = tmp_path / "insp.png", tmp_path / "insp.json"
    code = main(["inspect", "--pipe", "pipe1", "--path", "circle", "--s", "0.65", "--json", str(js), "--plot", str(png)])
    text = capsys.readouterr().out
    assert code == 0, text
    assert "waypoint error" in text and "min clearance" in text
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 20_000
    assert json.loads(js.read_text())["success"] is True
    for argv in (["--path", "hexagon"], ["--controller", "lqr"]):
        with pytest.raises(SystemExit) as exc:
            main(["inspect", *argv])
        assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "--path" in err and "--controller" in err and err.count("hrmopt: error:") == 2
    assert main(["inspect", "--json", str(tmp_path / "missing" / "x.json")]) == 2
    assert "--json" in capsys.readouterr().err


def test_a_mission_that_succeeds_can_leave(robot):
    """S-bend at s = 0.42: insertion pins the rail at its exit limit; inspection must not pass it."""
    from hrmopt import crawl_out, plan_insertion
    from hrmopt.pipe import Pipe

    pipe = Pipe.from_dict({"name": "sbend", "radius": 0.1, "segments": [
        {"straight": 0.2}, {"bend": {"angle_deg": 50, "radius": 0.25, "plane_deg": 0}},
        {"bend": {"angle_deg": 50, "radius": 0.25, "plane_deg": 180}}, {"straight": 0.4}]})
    plan = plan_insertion(robot, pipe, {"s": 0.42})
    assert plan.success
    insp = inspect_path(robot, pipe, "circle", 0.42, q_start=plan.configuration.q)
    assert insp.success, insp.error
    exit_floor = robot.q_lower[0] + robot.arm_length_m
    assert insp.executed.q[:, 0].min() >= exit_floor
    out = crawl_out(robot, pipe, insp.executed.q_end)
    assert out.success and out.report is not None and out.report.min_clearance_m >= 0.0


def test_a_path_whose_start_cannot_be_reached_is_a_failed_result(robot, pipes, capsys):
    """s = 0.05 m: no insertion configuration reaches the path's start. The result (and the CLI, exit
    code 3) says which constraint is violated and by how much; nothing is planned or executed."""
    from hrmopt.errors import InfeasibleError

    pipe = pipes["pipe1"]
    res = inspect_path(robot, pipe, "circle", s=0.05)
    assert not res.success and res.error.startswith("start: no insertion configuration reaches")
    assert "tube violated by" in res.error and "rail is at its lower bound" in res.error
    assert res.plan.failed_index == 0 and len(res.executed.t_s) == 1
    assert res.min_clearance_m < 0.0  # the start it would need collides: the certificate says so
    with pytest.raises(InfeasibleError, match="tube"):
        start_configuration(robot, pipe, inspection_path(pipe, "circle", 0.05).start)
    assert main(["inspect", "--pipe", "pipe1", "--s", "0.05"]) == 3
    assert "FAILED: start: no insertion configuration reaches" in capsys.readouterr().out


def test_a_waypoint_without_solution_names_the_violated_constraint(robot, pipes):
    """A circle at s = 0.3 m from the s = 0.65 m start: the inspection's rail travel cannot get there."""
    pipe = pipes["pipe1"]
    q0 = start_configuration(robot, pipe, {"s": 0.65})
    res = inspect_path(robot, pipe, "circle", s=0.3, q_start=q0)
    assert not res.success and res.plan.failed_index == 0
    m = re.fullmatch(r"plan: waypoint 0 \[.+\]: (\w+) violated by ([\d.]+) m: the rail is at the lower bound given "
                     r"to this solve \((-?[\d.]+) m\) and the target cannot be reached from there inside the tube",
                     res.error)
    assert m is not None, res.error
    travel = InspectionPlanner(robot, pipe).options.rail_travel_m
    assert float(m.group(2)) > 0.1 and float(m.group(3)) == pytest.approx(q0[0] - travel, abs=1e-5)


def test_trajectory_repr_is_a_summary():
    traj = Trajectory(np.array([0.0, 0.5, 1.0]), np.zeros((3, 9)), ("insert", "insert", "exit"), {"kind": "mission"})
    assert repr(traj) == "Trajectory(3 samples over 1.00 s, nq = 9, phases ['insert', 'exit'], kind 'mission')"


def test_inspect_command_takes_the_path_size(capsys):
    assert main(["inspect", "--pipe", "pipe1", "--size", "0.03"]) == 0
    assert "circle at s = 0.650 m" in capsys.readouterr().out
    assert main(["inspect", "--pipe", "pipe1", "--size", "0.5"]) == 2
    assert "radius_m = 0.5 is invalid" in capsys.readouterr().err
