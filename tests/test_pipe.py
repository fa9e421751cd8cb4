"""Pipe specification, centerline geometry, targets and the wall."""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest

from hrmopt import Pipe, PipeSpecError, TargetError

CUSTOM = """
name: spool
radius: 0.08
segments:
  - straight: 0.3
  - bend: {angle_deg: 60, radius: 0.25, plane_deg: 45}
  - straight: 0.5
"""


def test_design_reference_values(pipe1: Pipe, pipe2: Pipe) -> None:
    assert pipe1.length_m == pytest.approx(1.014159, abs=1e-6)
    np.testing.assert_allclose(pipe1.point(pipe1.length_m), [0.45, 0.65, 0.0], atol=1e-12)
    np.testing.assert_allclose(pipe1.tangent(pipe1.length_m), [0, 1, 0], atol=1e-12)
    assert pipe2.length_m == pytest.approx(1.228319, abs=1e-6)
    np.testing.assert_allclose(pipe2.point(pipe2.length_m), [0.40, 0.50, 0.50], atol=1e-12)
    np.testing.assert_allclose(pipe2.tangent(pipe2.length_m), [0, 0, 1], atol=1e-12)


@pytest.mark.parametrize("name", ["pipe1", "pipe2"])
def test_frame_is_orthonormal_and_tangent_is_derivative(pipes: dict, name: str) -> None:
    pipe = pipes[name]
    for s in np.linspace(-0.2, pipe.length_m + 0.2, 57):
        F = pipe.frame(s)
        np.testing.assert_allclose(F.T @ F, np.eye(3), atol=1e-12)
        assert np.linalg.det(F) == pytest.approx(1.0)
        h = 1e-6
        fd = (pipe.point(s + h) - pipe.point(s - h)) / (2 * h)
        np.testing.assert_allclose(fd, F[:, 0], atol=1e-5)  # C1 joins: FD error ~ h / R_bend


@pytest.mark.parametrize("name", ["pipe1", "pipe2"])
def test_casadi_centerline_matches_numeric(pipes: dict, name: str) -> None:
    pipe = pipes[name]
    s = ca.SX.sym("s")
    f = ca.Function("c", [s], [pipe.casadi_point(s)])
    for x in np.linspace(-0.5, pipe.length_m + 0.3, 101):
        np.testing.assert_allclose(np.array(f(x)).ravel(), pipe.point(x), atol=1e-14)


@pytest.mark.parametrize("name", ["pipe1", "pipe2"])
def test_closest_arc_length_matches_dense_search(pipes: dict, name: str) -> None:
    pipe = pipes[name]
    rng = np.random.default_rng(7)
    s_dense = np.linspace(-0.5, pipe.length_m + 0.3, 40001)
    c_dense = pipe.points(s_dense)
    pts = np.array([pipe.cross_section_point(s, rng.uniform(-0.07, 0.07, 2)) for s in rng.uniform(0, pipe.length_m, 60)])
    s_fast, d_fast = pipe.closest_arc_lengths(pts)
    for p, sf, df in zip(pts, s_fast, d_fast):
        d = np.linalg.norm(c_dense - p, axis=1)
        assert df == pytest.approx(d.min(), abs=1e-6)
        assert np.linalg.norm(pipe.point(sf) - p) == pytest.approx(df, abs=1e-12)


def test_targets_from_arc_length_and_offset(pipe1: Pipe) -> None:
    np.testing.assert_allclose(pipe1.target({"s": 0.65}), [0.45, 0.285841, 0.0], atol=1e-6)
    t = pipe1.target({"s": 0.1, "offset": [0.02, -0.03]})
    np.testing.assert_allclose(t, [0.1, 0.02, -0.03], atol=1e-12)
    np.testing.assert_allclose(pipe1.target([0.1, 0.0, 0.01]), [0.1, 0.0, 0.01])


@pytest.mark.parametrize(
    "spec, field",
    [
        ({"s": 2.0}, "target.s"),
        ({"s": float("nan")}, "target.s"),
        ({"s": 0.3, "offset": [0.2, 0.0]}, "target.offset"),
        ({"s": 0.3, "bogus": 1}, "target.bogus"),
        ([0.1, 0.5, 0.0], "target"),
        ([-0.2, 0.0, 0.0], "target"),
        ([0.1, 0.0], "target"),
        ("abc", "target"),
        (["a", "b", "c"], "target"),
        ([[0.1, 0.0], [0.0]], "target"),
        ([0.1j, 0.0, 0.0], "target"),
        ({"s": 0.3, "offset": "ab"}, "target.offset"),
    ],
)
def test_bad_targets_raise(pipe1: Pipe, spec: object, field: str) -> None:
    with pytest.raises(TargetError) as exc:
        pipe1.target(spec)
    assert exc.value.field == field


@pytest.mark.parametrize(
    "mutate, field",
    [
        (lambda d: d.update(colour="red"), "colour"),
        (lambda d: d.update(radius=-0.1), "radius"),
        (lambda d: d.update(radius=float("nan")), "radius"),
        (lambda d: d["segments"].__setitem__(0, {"straight": 0.0}), "segments[0].straight"),
        (lambda d: d["segments"][1]["bend"].update(radius=0.05), "segments[1].bend.radius"),
        (lambda d: d["segments"][1]["bend"].update(angle_deg=270), "segments[1].bend.angle_deg"),
        (lambda d: d["segments"][1]["bend"].update(twist=3), "segments[1].bend.twist"),
        (lambda d: d["segments"].append({"spiral": 1}), "segments[3].spiral"),
        (lambda d: d.update(segments=[]), "segments"),
    ],
)
def test_bad_specs_name_the_field(mutate, field: str) -> None:  # type: ignore[no-untyped-def]
    spec = Pipe.load("pipe1").to_dict()
    mutate(spec)
    with pytest.raises(PipeSpecError) as exc:
        Pipe.from_dict(spec)
    assert exc.value.field == field


def test_yaml_roundtrip_and_custom_pipe(tmp_path) -> None:  # type: ignore[no-untyped-def]
    path = tmp_path / "spool.yaml"
    path.write_text(CUSTOM)
    pipe = Pipe.load(str(path))
    assert pipe.name == "spool"
    assert pipe.length_m == pytest.approx(0.3 + math.radians(60) * 0.25 + 0.5)
    # The bend turns towards d = cos45 n + sin45 b: the exit tangent is tilted 60 deg from x.
    t_end = pipe.tangent(pipe.length_m)
    assert t_end[0] == pytest.approx(math.cos(math.radians(60)))
    assert t_end[1] == pytest.approx(t_end[2])
    assert Pipe.from_dict(pipe.to_dict()).length_m == pytest.approx(pipe.length_m)


def test_missing_and_malformed_files(tmp_path) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(PipeSpecError):
        Pipe.load(str(tmp_path / "missing.yaml"))
    bad = tmp_path / "bad.yaml"
    bad.write_text("radius: [0.1\nsegments: {")
    with pytest.raises(PipeSpecError):
        Pipe.from_yaml(bad)
    with pytest.raises(PipeSpecError):
        Pipe.load("pipe9")


def test_wall_mesh_vertices_lie_on_the_wall(pipe2: Pipe) -> None:
    v, t = pipe2.wall_mesh()
    d = pipe2.distances_to_centerline(v)
    np.testing.assert_allclose(d, pipe2.radius_m, atol=1e-12)
    assert t.max() < len(v)
    assert 0 < pipe2.wall_tolerance_m < 2e-4


@pytest.mark.parametrize("name", ["pipe1", "pipe2", "sbend"])
def test_casadi_closest_matches_numeric(pipes: dict, name: str) -> None:
    """Pipe.casadi_closest (the x0 arc lengths, the guess's projection) is closest_arc_lengths, extensions included."""
    pipe = pipes.get(name) or Pipe.from_dict({"name": "sbend", "radius": 0.1, "segments": [
        {"straight": 0.2}, {"bend": {"angle_deg": 50, "radius": 0.25, "plane_deg": 0}},
        {"bend": {"angle_deg": 50, "radius": 0.25, "plane_deg": 180}}, {"straight": 0.4}]})
    rng = np.random.default_rng(3)
    pts = pipe.points(rng.uniform(-0.4, pipe.length_m + 0.4, 200)) + rng.normal(0.0, 0.05, (200, 3))
    P = ca.SX.sym("P", 3, len(pts))
    s_sx, d2_sx = pipe.casadi_closest(P)
    s_num, d_num = pipe.closest_arc_lengths(pts)
    s_c, d2_c = (np.array(v).ravel() for v in ca.Function("closest", [P], [s_sx, d2_sx])(pts.T))
    np.testing.assert_allclose(np.sqrt(d2_c), d_num, atol=1e-12)
    np.testing.assert_allclose(s_c, s_num, atol=1e-12)
