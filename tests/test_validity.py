"""StateValidator: validity of states and straight motions for other planners."""

from __future__ import annotations

import numpy as np
import pytest

from hrmopt import HRM, ClearanceChecker, InputError, Pipe, StateValidator, plan_configuration


@pytest.fixture(scope="module")
def validator(robot: HRM, pipe1: Pipe) -> StateValidator:
    return StateValidator(robot, pipe1, d_safe=0.03)


@pytest.fixture(scope="module")
def q_planned(robot: HRM, pipe1: Pipe) -> np.ndarray:
    return plan_configuration(robot, pipe1, {"s": 0.65}).q


def joint_margin(robot: HRM, pipe: Pipe, q: np.ndarray, d_safe: float) -> float:
    """R - d_safe - distance of the joint centres P_2 .. P_(n+1) to the centerline, by projection."""
    ends = robot.joint_positions(q)[1:]
    return pipe.radius_m - d_safe - max(pipe.project(p)[1] for p in ends)


def test_clearance_is_the_smaller_of_capsule_and_joint_margins(robot, pipe1, validator, q_planned) -> None:
    rng = np.random.default_rng(7)
    qs = q_planned + rng.normal(0.0, [0.005] + [0.03] * 8, (40, 9))
    values = validator.batch(qs)
    checker = ClearanceChecker(robot, pipe1)
    for q, value in zip(qs, values):
        coal = checker(q).min_m
        exact = min(joint_margin(robot, pipe1, q, 0.03), coal)
        assert value <= exact + 1e-9  # a lower bound ...
        if coal > 0.0:
            assert value >= exact - 2 * pipe1.wall_tolerance_m - 2e-5  # ... and a tight one
    assert validator.clearance(qs[3]) == pytest.approx(values[3], abs=validator.certifier.tolerance_m + 1e-9)


def test_is_valid_agrees_with_clearance_and_limits(robot, validator, q_planned) -> None:
    assert validator.is_valid(q_planned) and validator.clearance(q_planned) >= 0.0
    outside = q_planned.copy()
    outside[2] = robot.q_upper[2] + 0.01
    assert not validator.is_valid(outside)
    bent = q_planned.copy()
    bent[1] += 0.6  # swings the whole arm into the wall
    assert validator.clearance(bent) < 0.0 and not validator.is_valid(bent)
    flags = validator.valid_batch(np.array([q_planned, outside, bent]))
    assert flags.tolist() == [True, False, False]


def test_motion_valid_is_continuous(robot, validator) -> None:
    """A swing of the base joint: valid between two valid states, invalid as soon as it reaches too far."""
    q_a = robot.q_straight(-0.6)
    q_a[1] = -0.05
    q_b = q_a.copy()
    q_b[1] = 0.05
    assert validator.is_valid(q_a) and validator.is_valid(q_b)
    cert = validator.motion_certificate(q_a, q_b)
    assert validator.motion_valid(q_a, q_b) and cert.min_clearance_m >= 0.0
    samples = [q_a + u * (q_b - q_a) for u in np.linspace(0.0, 1.0, 41)]
    assert cert.min_clearance_m <= min(validator.clearance(q) for q in samples) + 1e-12
    far = q_a.copy()
    far[1] = 0.6
    assert not validator.is_valid(far) and not validator.motion_valid(q_a, far)


def test_batch_of_ten_thousand(robot, validator, q_planned) -> None:
    assert validator.wait_compiled(300.0)
    rng = np.random.default_rng(1)
    qs = rng.uniform(robot.q_lower, robot.q_upper, (10_000, robot.nq))
    qs[:5000] = q_planned + rng.normal(0.0, 0.01, (5000, 9))
    values = validator.batch(qs)
    assert values.shape == (10_000,) and np.all(np.isfinite(values))
    pick = rng.choice(10_000, 30, replace=False)
    np.testing.assert_allclose(values[pick], [validator.clearance(q) for q in qs[pick]],
                               atol=validator.certifier.tolerance_m + 1e-9)  # compiled vs the certifier
    # small batches take the same C path: the same values, state by state
    np.testing.assert_array_equal(validator.batch(qs[:1]), values[:1])
    np.testing.assert_array_equal(validator.batch(qs[17:22]), values[17:22])


def test_bad_input_names_the_field(robot, pipe1, validator) -> None:
    with pytest.raises(InputError, match="q"):
        validator.is_valid(np.zeros(5))
    for bad in ("abc", ["a"] * 9, [[0.0, 1.0], [2.0]], np.ones(9) * 1j):  # no numpy error or ComplexWarning
        with pytest.raises(InputError, match="q"):
            validator.is_valid(bad)
        with pytest.raises(InputError, match="q_a"):
            validator.motion_valid(bad, np.zeros(9))
    with pytest.raises(InputError, match="Q"):
        validator.valid_batch([[0.0] * 9, [1.0, 2.0]])
    with pytest.raises(InputError, match="Q"):
        validator.batch(np.ones((3, 9)) * 1j)
    with pytest.raises(InputError, match="q"):
        validator.clearance(np.full(9, np.nan))
    with pytest.raises(InputError, match=r"Q\[1\]"):
        validator.batch(np.array([np.zeros(9), np.full(9, np.inf)]))
    with pytest.raises(InputError, match="Q"):
        validator.batch(np.zeros((4, 3)))
    with pytest.raises(InputError, match="q_b"):
        validator.motion_valid(np.zeros(9), np.zeros(8))
    with pytest.raises(InputError, match="d_safe"):
        StateValidator(robot, pipe1, d_safe=0.2)


# ------------------------------------------------------------------ fast path
def _exact_valid(validator: StateValidator, qs: np.ndarray) -> np.ndarray:
    """The certifier's verdict alone: inside the limits and certified clearance >= 0."""
    robot = validator.robot
    inside = np.all((qs >= robot.q_lower - 1e-9) & (qs <= robot.q_upper + 1e-9), axis=1)
    return inside & (validator.certifier.configuration_bounds(qs).min(axis=1) >= 0.0)


def _near_wall(validator: StateValidator, rng: np.random.Generator, q_planned: np.ndarray, pairs: int) -> np.ndarray:
    """States within 1e-8 .. 1e-3 (in q) of the validity boundary, on both sides of it.

    Bisects straight segments from valid states near ``q_planned`` to invalid ones on the
    certifier's clearance, then steps off the boundary point along each segment.
    """
    robot = validator.robot
    a = q_planned + rng.normal(0.0, 0.003, (4 * pairs, robot.nq))
    a = a[_exact_valid(validator, a)][:pairs]
    b = np.clip(a + rng.normal(0.0, 0.3, a.shape), robot.q_lower, robot.q_upper)
    keep = ~_exact_valid(validator, b)
    a, b = a[keep], b[keep]
    lo, hi = np.zeros(len(a)), np.ones(len(a))
    for _ in range(40):
        mid = (lo + hi) / 2
        ok = _exact_valid(validator, a + mid[:, None] * (b - a))
        lo, hi = np.where(ok, mid, lo), np.where(ok, hi, mid)
    unit = (b - a) / np.linalg.norm(b - a, axis=1)[:, None]
    steps = np.r_[-np.logspace(-8, -3, 6), np.logspace(-8, -3, 6)]
    edge = a + lo[:, None] * (b - a)
    return (edge[:, None, :] + steps[None, :, None] * unit[:, None, :]).reshape(-1, robot.nq)


@pytest.mark.parametrize("name", ["pipe1", "pipe2"])
@pytest.mark.parametrize("d_safe", [0.03, 0.0])
def test_fast_path_gives_the_certifiers_verdict(robot, pipes, name, d_safe, monkeypatch) -> None:
    """Thousands of random and near-wall states: is_valid / valid_batch equal the certifier's sign."""
    pipe = pipes[name]
    validator = StateValidator(robot, pipe, d_safe=d_safe)
    q_planned = plan_configuration(robot, pipe, {"s": 0.65}).q
    rng = np.random.default_rng(11)
    uniform = rng.uniform(robot.q_lower - 0.05, robot.q_upper + 0.05, (2000, robot.nq))  # some outside the limits
    near = q_planned + rng.normal(0.0, 0.02, (2000, robot.nq))
    qs = np.vstack([uniform, near, _near_wall(validator, rng, q_planned, 150)])
    exact = _exact_valid(validator, qs)
    verdicts = validator.fast_verdicts(qs)
    counts = {v: int(np.sum(verdicts == v)) for v in (-2.0, -1.0, 0.0, 1.0)}
    assert all(c >= 20 for c in counts.values()), counts  # every verdict is exercised
    assert np.all(exact[verdicts == 1.0]) and not np.any(exact[verdicts <= -1.0])  # each verdict is sound
    assert np.mean(verdicts[:4000] == 0.0) < 0.01  # away from the boundary the certifier is rarely needed
    assert validator.wait_compiled(300.0)  # valid_batch from batch's C values, the band left to the certifier
    np.testing.assert_array_equal(validator.valid_batch(qs), exact)
    values, tol = validator.batch(qs), validator.certifier.tolerance_m
    assert np.sum((values < tol / 2 + 1e-9) & (values >= -tol - 1e-9)) >= 20  # the band is exercised
    assert [validator.is_valid(q) for q in qs.tolist()] == exact.tolist()
    monkeypatch.setattr(type(validator._clearance().native), "is_compiled", property(lambda self: False))
    np.testing.assert_array_equal(validator.valid_batch(qs), exact)  # before batch's C: from the verdicts


def test_compiled_and_interpreted_fast_paths_agree(robot, pipe1, validator, q_planned) -> None:
    assert validator.wait_compiled(300.0)  # C compiled (once per machine) and loaded
    assert validator.fast_path_compiled
    rng = np.random.default_rng(5)
    qs = np.vstack([rng.uniform(robot.q_lower, robot.q_upper, (500, 9)), q_planned + rng.normal(0.0, 0.02, (500, 9))])
    compiled = validator.fast_verdicts(qs)
    _, chunk, fine = validator._functions().interpreted  # CasADi's virtual machine, as before the compile finished
    padded = np.zeros((chunk.nnz_in(0) // 9, 9))  # its input: a chunk of configurations, row-major
    padded[:len(qs)] = qs
    interpreted = np.array(chunk(padded.ravel())).ravel()[:len(qs)]
    undecided = np.flatnonzero(interpreted == 0.0)
    assert len(undecided) > 0  # the second stage is exercised too
    interpreted[undecided] = [float(fine(qs[k])) for k in undecided]
    np.testing.assert_array_equal(compiled, interpreted)
    assert [validator.fast_verdict(q) for q in qs[:50]] == compiled[:50].tolist()


def test_fast_path_input_handling(robot, validator, q_planned) -> None:
    assert validator.is_valid(q_planned.tolist()) and validator.is_valid(tuple(q_planned))
    assert validator.fast_verdict(np.zeros(5)) == 0.0  # malformed: left to the checks of the certifier path
    with pytest.raises(InputError, match="q"):
        validator.is_valid(np.full(9, np.nan))
    with pytest.raises(InputError, match="q"):
        validator.is_valid(q_planned[None])
    with pytest.raises(InputError, match="q"):
        validator.is_valid(0.5)  # type: ignore[arg-type]
    assert validator.valid_batch(np.empty((0, 9))).shape == (0,)
    margin_links, margin_joints = validator.fast_margins_m
    assert margin_joints == pytest.approx(validator.certifier.tolerance_m / 2, rel=1e-3)
    # second stage, 16 parts per link: sag 10 / m * (0.1 m / 16)^2 / 8 = 0.049 mm
    assert margin_links - margin_joints == pytest.approx(10.0 * (0.1 / 16) ** 2 / 8, rel=1e-3)


# ------------------------------------------------------------------ batch(): compiled values
def _dense_exact(validator: StateValidator, qs: np.ndarray, points_per_link: int = 400) -> np.ndarray:
    """The signed clearance measured on ``points_per_link`` + 1 points per link axis and at the joint centres.

    The points are on the links, so this is an upper bound of the exact value (and within the
    sag of 400 parts, 10 / m * (0.1 m / 400)^2 / 8 = 0.08 um, of it while the link axes stay inside the
    tube; far outside, where the closest centerline point jumps, sampling converges more slowly).
    """
    robot, pipe = validator.robot, validator.pipe
    ends = robot.link_ends_batch(qs)
    u = np.linspace(0.0, 1.0, points_per_link + 1)
    pts = ends[:, :-1, None] + u[None, None, :, None] * (ends[:, 1:] - ends[:, :-1])[:, :, None]
    d = pipe.distances_to_centerline(pts.reshape(-1, 3)).reshape(len(qs), -1)
    capsule = pipe.radius_m - robot.link_radius_m - pipe.wall_tolerance_m - d.max(axis=1)
    joints = pipe.radius_m - validator.d_safe - pipe.distances_to_centerline(ends[:, 1:].reshape(-1, 3))
    return np.minimum(capsule, joints.reshape(len(qs), -1).min(axis=1))


@pytest.mark.parametrize("name", ["pipe1", "pipe2"])
@pytest.mark.parametrize("d_safe", [0.03, 0.0])
def test_batch_is_the_certifiers_value_within_tolerance(robot, pipes, name, d_safe) -> None:
    """2 000 random states: certified (<= dense sampling, <= Coal) and within tolerance_m of the certifier."""
    pipe = pipes[name]
    validator = StateValidator(robot, pipe, d_safe=d_safe)
    assert validator.wait_compiled(300.0)  # the C path (until then batch is the certifier)
    q_planned = plan_configuration(robot, pipe, {"s": 0.65}).q
    rng = np.random.default_rng(3)
    qs = np.vstack([rng.uniform(robot.q_lower, robot.q_upper, (1000, robot.nq)),
                    q_planned + rng.normal(0.0, 0.02, (1000, robot.nq))])
    values = validator.batch(qs)
    certifier = validator.certifier.configuration_bounds(qs).min(axis=1)
    tol = validator.certifier.tolerance_m
    assert np.all(values >= certifier - tol - 1e-9), (certifier - values).max()
    assert (certifier - values).max() > 0.5 * tol  # the fine stage's sag is used, not hidden by the check
    signs = validator._clearance().sign_values(qs)  # valid_batch's: the value, or an upper bound below -tol
    same = signs == values
    assert np.all(same | ((signs < -tol) & (values <= signs))) and (~same).sum() > 50
    refined = validator._clearance().refined(qs)  # links through the wall: the branch and bound in C
    assert refined.mean() > (0.3 if d_safe == 0.0 else 0.002), refined.mean()
    exact = _dense_exact(validator, qs)
    assert np.all(values <= exact + 1e-9), (values - exact).max()
    inside = values > -(robot.link_radius_m + pipe.wall_tolerance_m)  # axes in the tube: the sampled d is smooth
    assert inside.sum() > 900 and np.all(values[inside] >= exact[inside] - tol - 1e-7), (exact - values)[inside].max()
    checker = ClearanceChecker(robot, pipe)
    near = np.flatnonzero(np.abs(values) < 0.02)[:100]  # Coal's clearance (a lower bound of it): slow, a few
    coal = np.array([checker(q).min_m for q in qs[near]])
    assert len(near) >= 50 and np.all(values[near] <= coal + 1e-9)


def test_pruned_batch_is_exact_and_the_fallback_is_the_certifier(robot, pipe1, validator, q_planned,
                                                                 monkeypatch) -> None:
    """The C's pruning changes no value; before the C is compiled, batch returns the certifier's values."""
    assert validator.wait_compiled(300.0)
    rng = np.random.default_rng(9)
    qs = np.vstack([rng.uniform(robot.q_lower, robot.q_upper, (700, 9)), q_planned + rng.normal(0.0, 0.02, (700, 9))])
    fast = validator._clearance()
    pruned = validator.batch(qs)
    assert np.all(np.isfinite(pruned))
    np.testing.assert_array_equal(pruned, fast.values(qs, prune=False))  # every point on every centerline piece
    monkeypatch.setattr(type(fast.native), "is_compiled", property(lambda self: False))
    assert not validator.fast_path_compiled
    np.testing.assert_array_equal(validator.batch(qs[:50]), validator.certifier.configuration_bounds(qs[:50]).min(axis=1))
    assert fast.links.fine_parts == [26] * 8 and fast.links.fine_sag_m <= validator.certifier.tolerance_m  # 10 * (0.1/26)^2 / 8

THREE_BENDS = {"name": "three-bends", "radius": 0.1, "segments": [
    {"straight": 0.3}, {"bend": {"angle_deg": 50, "radius": 0.35, "plane_deg": 20}}, {"straight": 0.1},
    {"bend": {"angle_deg": 40, "radius": 0.5, "plane_deg": 200}}, {"bend": {"angle_deg": 30, "radius": 0.3, "plane_deg": 90}},
    {"straight": 0.6}]}


@pytest.mark.parametrize("d_safe", [0.03, 0.0])
@pytest.mark.parametrize("shape", ["straight", "three bends, 16 joints"])
def test_batch_on_other_pipes_and_robots(shape, d_safe) -> None:
    """The C is generated for any pipe and joint count: certified and within tolerance of the certifier."""
    from hrmopt.robot import RobotDescription

    if shape == "straight":
        robot = HRM.default()
        pipe = Pipe.from_dict({"name": "plain", "radius": 0.09, "segments": [{"straight": 1.2}]})
    else:
        robot = HRM(RobotDescription(n_joints=16, link_length_m=0.05, rail_lower_m=-1.6))
        pipe = Pipe.from_dict(THREE_BENDS)
    validator = StateValidator(robot, pipe, d_safe=d_safe)
    assert validator.wait_compiled(300.0)
    rng = np.random.default_rng(5)
    straight = robot.q_straight(-0.3)
    qs = np.vstack([rng.uniform(robot.q_lower, robot.q_upper, (300, robot.nq)),
                    np.clip(straight + rng.normal(0.0, 0.02, (300, robot.nq)), robot.q_lower, robot.q_upper)])
    values = validator.batch(qs)
    certifier = validator.certifier.configuration_bounds(qs).min(axis=1)
    tol = validator.certifier.tolerance_m
    assert np.all(np.abs(values - certifier) <= tol + 1e-9), np.abs(values - certifier).max()
    assert np.all(values <= _dense_exact(validator, qs) + 1e-9)
    assert (values > 0.0).sum() > 150  # near the axis: many valid states, not only failures
    raw = validator._clearance().native.function
    pruned, exhaustive = raw(qs, True, False), raw(qs, False, False)  # the C's own outputs: values, refined flags
    np.testing.assert_array_equal(pruned[0], exhaustive[0])
    np.testing.assert_array_equal(pruned[1], exhaustive[1])
    if d_safe == 0.0:  # the capsules hold the minimum: their fine sag and the branch and bound are used
        assert pruned[1].mean() > 0.3
        if shape != "straight":  # (no bend: kappa = 0, no sag)
            assert (certifier - values).max() > 0.5 * tol


def test_batch_without_a_compiler_is_the_certifier(robot, tmp_path, monkeypatch, caplog) -> None:
    import logging

    import hrmopt.codegen as codegen

    monkeypatch.setenv("HRMOPT_CACHE", str(tmp_path))
    monkeypatch.setenv("CC", "false")  # a compiler that fails at once
    monkeypatch.setattr(codegen, "_BUILDS", {})
    pipe = Pipe.from_dict({**THREE_BENDS, "name": "no-compiler", "radius": 0.095})  # a library no test built
    with caplog.at_level(logging.WARNING, logger="hrmopt"):
        validator = StateValidator(robot, pipe)
        assert not validator.wait_compiled(120.0) and not validator.fast_path_compiled
    assert "keeping the certifier for StateValidator.batch" in caplog.text
    qs = robot.q_straight(-0.3) + np.random.default_rng(2).normal(0.0, 0.02, (20, robot.nq))
    np.testing.assert_array_equal(validator.batch(qs), validator.certifier.configuration_bounds(qs).min(axis=1))
    assert not validator._clearance().refined(qs).any()
    with pytest.raises(InputError, match="Q"):
        validator._clearance().values(qs[0])  # one configuration as a 1-D array: the C would read past it
