"""``hrmopt demo``: the whole mission on the built-in default, as a new user runs it."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest

from hrmopt.cli import main
from hrmopt.demo import run_demo


def test_demo_writes_the_mission(tmp_path, capsys) -> None:  # type: ignore[no-untyped-def]
    out = tmp_path / "demo"
    assert main(["demo", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    for phase in ("configuration", "insertion", "inspection", "exit", "execution (emulated)"):
        assert phase in printed
    summary = json.loads((out / "summary.json").read_text())
    assert summary["ok"]
    phases = {p["phase"]: p for p in summary["phases"]}
    assert phases["configuration"]["tip_error_m"] <= 1e-6
    for name in ("insertion", "inspection", "exit"):
        assert phases[name]["min_clearance_m"] >= 0.0
    # the gravity-loaded emulated arm, compensated: read-back FK tracks the plan within 5 mm, and the
    # read-back arm is certified clear of the wall (within a few mm of the plan's clearance)
    execution = phases["execution (emulated)"]
    assert execution["tip_error_m"] < 0.005
    planned = min(phases[name]["min_clearance_m"] for name in ("insertion", "inspection", "exit"))
    assert 0.0 <= execution["min_clearance_m"] and execution["min_clearance_m"] > planned - 0.005
    for name in ("configuration.json", "insertion.json", "inspection.json", "exit.json", "mission_trajectory.json",
                 "execution.json", "insertion_steps.png", "inspection_tracking.png", "mission_joints.png",
                 "mission.html"):
        assert (out / name).stat().st_size > 500, name
    on_disk = sorted(f.name for f in out.iterdir())
    assert sorted(f.rsplit("/", 1)[-1] for f in summary["files"]) == on_disk  # summary.json included
    assert re.search(rf"\({len(on_disk)} files\)", printed), printed.splitlines()[-1]
    traj = json.loads((out / "mission_trajectory.json").read_text())
    assert {"insert", "inspect", "exit"} <= set(traj["phase"])
    rates = _joint_rates_by_phase(traj)
    # the exit retraces the insertion: no joint faster than there (0.01 rad/s for the inspection's small even-joint angles)
    assert np.all(rates["exit"] <= rates["insert"] + 0.01), (rates["exit"], rates["insert"])
    html = (out / "mission.html").read_text()
    assert "<script" in html and "http://" not in html.split("<body")[0]


def _joint_rates_by_phase(traj: dict) -> dict[str, np.ndarray]:  # type: ignore[type-arg]
    """Largest |d theta / dt| per joint [rad/s] over the sample steps that end in each phase."""
    t, q, phase = np.asarray(traj["t"]), np.asarray(traj["q"]), np.asarray(traj["phase"])
    rate = np.abs(np.diff(q[:, 1:], axis=0)) / np.diff(t)[:, None]
    return {name: rate[phase[1:] == name].max(axis=0) for name in set(phase)}


def test_demo_lists_every_file_it_writes(tmp_path) -> None:  # type: ignore[no-untyped-def]
    result = run_demo(out_dir=tmp_path / "d", execute=False, viewer=False)
    assert result.ok
    assert sorted(f.name for f in result.files) == sorted(f.name for f in (tmp_path / "d").iterdir())
    assert {"summary.json", "insertion_steps.png", "inspection_tracking.png", "mission_joints.png"} <= {
        f.name for f in result.files}


def test_mission_command_for_an_offset_target_records_what_it_ran(tmp_path, capsys) -> None:  # type: ignore[no-untyped-def]
    import json

    out = tmp_path / "m"
    code = main(["mission", "--pipe", "pipe2", "--s", "0.6", "--offset", "0.01", "-0.01", "--path", "triangle",
                 "--size", "0.08", "--out", str(out), "--no-exec"])
    printed = capsys.readouterr().out
    assert code == 0, printed
    record = json.loads((out / "mission.json").read_text())
    assert record["ok"] and record["pipe"]["name"] == "pipe2" and record["robot"]["n_joints"] == 8
    target = np.array(record["target_m"])
    from hrmopt import Pipe

    np.testing.assert_allclose(target, Pipe.load("pipe2").target({"s": 0.6, "offset": [0.01, -0.01]}), atol=1e-12)
    assert all(p["min_clearance_m"] is None or p["min_clearance_m"] >= 0.0 for p in record["phases"])
    assert sorted(f.name for f in out.iterdir()) == sorted(f.rsplit("/", 1)[-1] for f in record["files"])
    for f in out.glob("*.json"):  # strict JSON everywhere: no bare NaN or Infinity
        json.loads(f.read_text(), parse_constant=lambda c, name=f.name: pytest.fail(f"{name}: non-strict JSON {c}"))
    assert main(["mission", "--size", "-1", "--out", str(tmp_path / "bad")]) == 2
    capsys.readouterr()
    assert main(["mission", "--size", "0.5", "--out", str(tmp_path / "big")]) == 2  # rejected before planning
    said = capsys.readouterr()
    assert "size_m = 0.5 is invalid" in said.err and "planning the configuration" not in said.out + said.err


def test_a_failed_insertion_stops_the_mission_and_says_why(robot, pipe1, tmp_path) -> None:  # type: ignore[no-untyped-def]
    """s = 0.2 m: the configuration solves but its crawl collides; nothing is planned from it."""
    from hrmopt.crawl import plan_insertion
    from hrmopt.demo import run_mission

    result = run_mission(robot, pipe1, {"s": 0.2}, out_dir=tmp_path / "m", execute=False, viewer=False)
    assert not result.ok and [p.phase for p in result.phases] == ["configuration", "insertion"]
    insertion = result.phases[1]
    assert not insertion.ok and insertion.min_clearance_m < 0.0
    assert re.fullmatch(r"certified clearance -\d+\.\d\d mm < 0 at link \d, t = \d+\.\d\d s", insertion.note)
    assert sorted(p.name for p in result.files) == ["configuration.json", "insertion.json", "mission.json",
                                                    "summary.json"]
    plan = plan_insertion(robot, pipe1, {"s": 0.2})
    record = json.loads(plan.to_json())
    assert record["failure_reason"] == f"crawl: {insertion.note}" == f"crawl: {plan.insertion.failure_reason()}"
    assert json.loads(plan.insertion.to_json())["failure_reason"] == insertion.note
