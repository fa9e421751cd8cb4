"""The configuration NLP (Eq. 12): reference targets, random targets, custom pipes, failures."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from hrmopt import (
    HRM,
    ClearanceChecker,
    ConfigurationPlanner,
    InputError,
    Pipe,
    PlannerOptions,
    RobotDescription,
    TargetError,
    plan_configuration,
)
from hrmopt.robot_file import description_from_dict

REFERENCE_S = (0.55, 0.65, 0.75)


@pytest.fixture(scope="module")
def planners(robot: HRM, pipes: dict) -> dict:
    return {name: ConfigurationPlanner(robot, pipe, solver="sqp") for name, pipe in pipes.items()}


def assert_valid(robot: HRM, pipe: Pipe, res, d_safe: float = 0.03, links: bool = True) -> None:  # type: ignore[no-untyped-def]
    """Invariants of every successful result, measured independently of the solver."""
    assert res.success, (res.status, res.violated_constraint, res.violation)
    q = res.q
    assert np.linalg.norm(robot.tip_position(q) - res.target) <= 1e-6
    ends = robot.joint_positions(q)[1:]
    assert pipe.distances_to_centerline(ends).max() <= pipe.radius_m - d_safe + 1e-7
    assert robot.within_limits(q)
    assert q[0] >= robot.q_lower[0] + robot.arm_length_m - 1e-9  # SCA start fits on the rail
    if links:
        c = ClearanceChecker(robot, pipe)(q)  # all links, straight from Coal
        assert c.min_m >= 0.0
        # The reported clearance is the certificate's: >= 0 and never above Coal (lower where a link crosses
        # the entrance plane: the certificate measures against the tube extended behind the entrance).
        assert 0.0 <= res.min_clearance_m <= c.min_m + 1e-9


@pytest.mark.parametrize("name", ["pipe1", "pipe2"])
@pytest.mark.parametrize("s", REFERENCE_S)
def test_reference_targets(robot: HRM, pipes: dict, planners: dict, name: str, s: float) -> None:
    res = planners[name].solve({"s": s})
    assert_valid(robot, pipes[name], res)  # includes Coal clearance >= 0 from a fresh ClearanceChecker
    assert res.solver == "sqp", res.status  # the SQP, not the Ipopt fallback
    assert res.tip_error_m <= 1e-6
    assert res.violated_constraint is None
    d = res.to_dict()
    assert d["status"] == "solved" and len(d["q"]) == 9 and d["pipe"] == name and d["solver"] == "sqp"


@pytest.fixture(scope="module")
def ipopt_planners(robot: HRM, pipes: dict) -> dict:
    return {name: ConfigurationPlanner(robot, pipe, solver="ipopt") for name, pipe in pipes.items()}


@pytest.mark.parametrize("name", ["pipe1", "pipe2"])
@pytest.mark.parametrize("s", REFERENCE_S)
def test_sqp_and_ipopt_reach_the_same_optimum(planners: dict, ipopt_planners: dict, name: str, s: float) -> None:
    """Same NLP, same start: the objectives agree to Ipopt's own tolerance (tol = 1e-6).

    Ipopt stops inside the barrier path with a scaled KKT error below 1e-6, so its
    objective sits above the optimum by up to about that; the SQP ends on a full
    step below 1e-4 of a locally quadratically convergent iteration (objective
    error ~1e-8). Measured gap: below 2e-7, the SQP lower.
    """
    sqp, ipopt = planners[name].solve({"s": s}), ipopt_planners[name].solve({"s": s})
    assert sqp.solver == "sqp" and ipopt.solver == "ipopt"
    assert sqp.success and ipopt.success
    assert abs(sqp.objective - ipopt.objective) <= 1e-6
    np.testing.assert_allclose(sqp.q, ipopt.q, atol=1e-3)  # the same local optimum


@pytest.mark.parametrize("sqp_max_iter", [0, 1])
def test_sqp_iteration_cap_falls_back_to_ipopt(robot: HRM, pipe1: Pipe, sqp_max_iter: int) -> None:
    res = ConfigurationPlanner(robot, pipe1, solver="sqp", sqp_max_iter=sqp_max_iter).solve({"s": 0.65})
    assert_valid(robot, pipe1, res)
    assert res.solver == "ipopt" and res.to_dict()["solver"] == "ipopt"


def test_interpreted_sqp_solves_like_the_compiled_one(robot: HRM, pipes: dict) -> None:
    """Before its C driver is compiled the SQP runs in Python (numpy, DAQP): the same iterates, the same point."""
    for pipe in pipes.values():
        python = ConfigurationPlanner(robot, pipe, solver="sqp", sqp_codegen=False)
        native = ConfigurationPlanner(robot, pipe, solver="sqp")  # fresh: no multipliers carried over yet
        assert native.compile_sqp(wait=True), "the SQP's C driver did not compile"
        for s in REFERENCE_S:
            a, b = python.solve({"s": s}), native.solve({"s": s})
            assert_valid(robot, pipe, a)
            assert_valid(robot, pipe, b)
            assert a.solver == b.solver == "sqp"
            assert a.iterations == b.iterations
            np.testing.assert_allclose(b.q, a.q, atol=1e-8)
            assert abs(a.min_clearance_m - b.min_clearance_m) <= 1e-9


def test_public_call_says_which_solver_solved(robot: HRM, pipe1: Pipe) -> None:
    res = plan_configuration(robot, pipe1, {"s": 0.65})  # the SQP by default, Ipopt on request
    assert res.success and res.solver == "sqp" and res.tip_error_m <= 1e-6
    ipopt = plan_configuration(robot, pipe1, {"s": 0.65}, solver="ipopt")
    assert ipopt.success and ipopt.solver == "ipopt" and ipopt.tip_error_m <= 1e-6
    assert abs(res.objective - ipopt.objective) <= 1e-6


@pytest.mark.parametrize("name", ["pipe1", "pipe2"])
def test_random_feasible_targets(robot: HRM, pipes: dict, planners: dict, name: str) -> None:
    """Seeded property test: 50 targets per pipe inside the reachable part of the pipe."""
    pipe, planner = pipes[name], planners[name]
    rng = np.random.default_rng({"pipe1": 1, "pipe2": 2}[name])
    for _ in range(50):
        s = rng.uniform(0.15, 0.72)
        r, ang = rng.uniform(0.0, 0.03), rng.uniform(0, 2 * math.pi)
        res = planner.solve({"s": s, "offset": [r * math.cos(ang), r * math.sin(ang)]})
        assert_valid(robot, pipe, res)


@pytest.mark.parametrize("objective", ["paper", "smooth"])
def test_paper_joint_mode_and_objectives(robot: HRM, pipe1: Pipe, objective: str) -> None:
    planner = ConfigurationPlanner(robot, pipe1, constraint="joints", objective=objective)
    res = planner.solve({"s": 0.65})
    assert_valid(robot, pipe1, res, links=False)


def test_joint_only_rule_lets_links_cut_corners_but_links_mode_does_not(robot: HRM, pipe1: Pipe) -> None:
    """The paper's rule checks joints only; in links mode every capsule stays clear (Coal)."""
    checker = ClearanceChecker(robot, pipe1)
    joints = ConfigurationPlanner(robot, pipe1, constraint="joints", objective="paper", d_safe=0.0)
    links = ConfigurationPlanner(robot, pipe1, objective="paper", d_safe=0.0)
    rj, rl = joints.solve({"s": 0.65}), links.solve({"s": 0.65})
    assert rj.success and rl.success
    assert checker(rj.q).min_m < 0.0  # with D_safe = 0 a joint-only plan puts a capsule in the wall
    assert checker(rl.q).min_m >= 0.0


def test_custom_yaml_pipe(robot: HRM, tmp_path) -> None:  # type: ignore[no-untyped-def]
    path = tmp_path / "spool.yaml"
    path.write_text(
        "name: spool\nradius: 0.09\nsegments:\n  - straight: 0.2\n"
        "  - bend: {angle_deg: 70, radius: 0.22, plane_deg: 135}\n  - straight: 0.6\n"
    )
    pipe = Pipe.from_yaml(path)
    planner = ConfigurationPlanner(robot, pipe)
    for s in (0.3, 0.45, 0.6):
        assert_valid(robot, pipe, planner.solve({"s": s, "offset": [0.01, -0.01]}))


def test_twelve_joint_robot(tmp_path) -> None:  # type: ignore[no-untyped-def]
    robot = HRM(RobotDescription(n_joints=12, link_length_m=0.08, rail_lower_m=-1.5))
    pipe = Pipe.from_dict({"name": "long", "radius": 0.1, "segments": [
        {"straight": 0.3}, {"bend": {"angle_deg": 90, "radius": 0.25, "plane_deg": 0}},
        {"straight": 0.2}, {"bend": {"angle_deg": 60, "radius": 0.25, "plane_deg": 90}}, {"straight": 0.4}]})
    res = plan_configuration(robot, pipe, {"s": 0.8})
    assert_valid(robot, pipe, res)
    assert len(res.q) == 13
    # the result records what it was solved for, and the file form rebuilds both
    d = json.loads(res.to_json())
    assert HRM(description_from_dict(d["robot"])).description == robot.description
    assert Pipe.from_dict(d["pipe_spec"]).to_dict() == pipe.to_dict()
    d["robot"]["name"] = "changed"
    assert res.to_dict()["robot"]["name"] == robot.description.name  # a copy, not the planner's own


def test_tip_axis_constraint(robot: HRM, pipe1: Pipe, planners: dict) -> None:
    s = 0.7
    axis = pipe1.tangent(s)
    res = planners["pipe1"].solve({"s": s}, tip_axis=axis, max_axis_angle_deg=5.0)
    assert_valid(robot, pipe1, res)
    x_tip = robot.tip_pose(res.q).rotation[:, 0]
    assert math.degrees(math.acos(np.clip(x_tip @ axis, -1, 1))) <= 5.0 + 1e-6


def test_warm_start_from_solution_is_fast_and_identical(planners: dict) -> None:
    p = planners["pipe2"]
    cold = p.solve({"s": 0.65})
    warm = p.solve({"s": 0.65}, q_init=cold.q)
    assert warm.success
    assert warm.iterations <= cold.iterations
    # The solvers stop within ~1e-5 rad of the optimum's q (SQP and Ipopt differ by up to 1.4e-5).
    np.testing.assert_allclose(warm.q, cold.q, atol=5e-5)


def test_unreachable_target_fails_with_diagnosis(planners: dict) -> None:
    res = planners["pipe1"].solve({"s": 1.0})  # beyond the reach of the arm on its rail
    assert not res.success
    assert res.violated_constraint == "tip_position"
    assert res.violation == pytest.approx(res.tip_error_m, rel=1e-6) and res.violation > 0.01
    assert res.solver == "ipopt"  # the SQP cannot converge on it: Ipopt's diagnosis is reported
    d = res.to_dict()
    assert d["status"] == "failed" and d["violated_constraint"] == "tip_position"
    assert res.q[0] == pytest.approx(0.0, abs=1e-6)  # the rail went as far as it can
    assert d["failure_reason"] == (f"tip_position violated by {res.violation:.3g} m: the rail is at its limit (0 m) "
                                   "and the target is beyond the arm's reach")


def test_target_near_the_entrance_names_the_rail_floor(robot, planners: dict) -> None:
    """s = 0.1 m needs the rail behind its floor (lower limit + arm length): the failure says so, and
    ConfigurationPlanner.solve(rail_bounds_m=...) solves it with the rail further back."""
    planner = planners["pipe1"]
    res = planner.solve({"s": 0.1})
    floor = robot.q_lower[0] + robot.arm_length_m
    assert not res.success and res.violated_constraint in ("tube", "tip_position")
    assert res.rail_bounds_m == pytest.approx((floor, robot.q_upper[0]))
    assert res.q[0] == pytest.approx(floor, abs=1e-6)
    assert f"the rail is at its lower bound ({floor:g} m" in res.failure_reason()
    freed = planner.solve({"s": 0.1}, rail_bounds_m=(robot.q_lower[0], robot.q_upper[0]))
    assert freed.success and freed.q[0] < floor - 0.05 and freed.min_clearance_m > 0.0


def test_plan_configuration_takes_planner_options(robot, pipe1) -> None:
    from hrmopt.configuration import PlannerOptions

    res = plan_configuration(robot, pipe1, {"s": 0.65}, PlannerOptions(objective="paper"), min_clearance_m=0.002)
    assert res.success and res.min_clearance_m >= 0.002 - 1e-9
    for bad in ({"d_safe": "x"}, {"min_clearance_m": None}, {"regularization": "a"}):
        with pytest.raises(InputError, match=next(iter(bad))):
            plan_configuration(robot, pipe1, {"s": 0.65}, **bad)


def test_target_near_wall_is_infeasible_not_an_error(planners: dict) -> None:
    res = planners["pipe1"].solve({"s": 0.1, "offset": [0.09, 0.0]})  # inside the pipe, but the capsule can't fit
    assert not res.success
    assert res.violated_constraint in ("tube", "tip_position", "link_clearance")
    assert res.violation > 0


@pytest.mark.parametrize(
    "target",
    [[np.nan, 0, 0], [0.1, 0.2], {"s": -1.0}, [0.3, 0.5, 0.5], {"s": 0.4, "offset": [0.5, 0]}],
)
def test_malformed_targets_raise(planners: dict, target) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(TargetError):
        planners["pipe1"].solve(target)


def test_malformed_options_raise(robot: HRM, pipe1: Pipe, planners: dict) -> None:
    with pytest.raises(InputError) as exc:
        ConfigurationPlanner(robot, pipe1, d_safe=0.2)
    assert exc.value.field == "d_safe"
    with pytest.raises(InputError):
        PlannerOptions(objective="fast").validate(robot, pipe1)
    with pytest.raises(InputError):
        PlannerOptions(solver="snopt").validate(robot, pipe1)  # type: ignore[arg-type]
    with pytest.raises(InputError):
        PlannerOptions(sqp_max_iter=-1).validate(robot, pipe1)
    with pytest.raises(InputError) as exc:
        planners["pipe1"].solve({"s": 0.5}, q_init=np.zeros(3))
    assert exc.value.field == "q_init"
    with pytest.raises(InputError):
        planners["pipe1"].solve({"s": 0.5}, max_change_rad=0.1)


def test_eq13_joint_change_bounds(robot: HRM, pipe1: Pipe, planners: dict) -> None:
    p = planners["pipe1"]
    base = p.solve({"s": 0.65})
    nxt = p.solve({"s": 0.65, "offset": [0.0, 0.02]}, q_init=base.q, q_prev=base.q, change_weight=1.0,
                  max_change_rad=0.15, rail_bounds_m=(base.q[0], base.q[0]))
    assert_valid(robot, pipe1, nxt)
    assert np.max(np.abs(nxt.q[1:] - base.q[1:])) <= 0.15 + 1e-9
    assert nxt.q[0] == pytest.approx(base.q[0], abs=1e-12)


def test_a_pipe_too_narrow_for_the_capsules_says_so(robot: HRM) -> None:
    narrow = Pipe.from_dict({"name": "narrow", "radius": 0.02, "segments": [{"straight": 0.5}]})
    with pytest.raises(InputError, match="too narrow for the robot's link capsules"):
        plan_configuration(robot, narrow, {"s": 0.3})


def test_solution_checks_agree_with_the_certifier_and_coal(robot: HRM, pipes: dict, planners: dict) -> None:
    """The compiled checks of a result: per-link bounds within the certifier's tolerance of its bisection,
    never above Coal; exact centerline distances of the checked points; the tip by Pinocchio."""
    rng = np.random.default_rng(5)
    for name, pipe in pipes.items():
        planner = planners[name]
        base = [planner.solve({"s": s}).q for s in REFERENCE_S]
        qs = [q + np.r_[0.0, rng.normal(0.0, 0.05, robot.n_joints)] for q in base for _ in range(4)]
        for q in base + qs:
            report = planner.checker(q)
            bisected = planner.certifier.configuration_bounds(q[None, :])[0]
            # Both are lower bounds: the fine parts within the tolerance on every link, the bisection only on the
            # links that may hold the minimum (it stops refining the others), so they agree at the minimum.
            tol = planner.certifier.tolerance_m
            assert np.all(report.link_clearance_m >= bisected - tol - 1e-9)
            assert abs(report.link_clearance_m.min() - bisected.min()) <= tol + 1e-9
            coal = ClearanceChecker(robot, pipe)(q)
            assert np.all(report.link_clearance_m <= coal.per_link_m + 1e-9)
            points = np.array(planner.nlp.point_fn(q)).T
            np.testing.assert_allclose(report.point_distances_m, pipe.distances_to_centerline(points), atol=1e-12)
            np.testing.assert_allclose(report.tip_m, robot.tip_position(q), atol=1e-12)


def test_initial_guess_lays_the_chain_inside_and_pulls_the_tip(robot: HRM, pipes: dict, planners: dict) -> None:
    """The compiled chain layer: joints within their limits, the tip pulled onto the target (or nearly)."""
    for name, pipe in pipes.items():
        for s in (0.3, *REFERENCE_S):
            for phase in (None, 0.0, math.pi / 2):
                target = pipe.target({"s": s, "offset": [0.01, -0.01]})
                q0 = planners[name].initial_guess(target, phase)
                assert robot.within_limits(q0)
                assert np.linalg.norm(robot.tip_position(q0) - target) <= 0.02
                straight = robot.q_straight(q0[0])
                assert np.linalg.norm(robot.tip_position(q0) - target) < np.linalg.norm(robot.tip_position(straight) - target)
