"""CLI functions: run_exec, run_hw_ping, run_hw_torque_off (exit codes, one-line errors, output)."""

from __future__ import annotations

import io
import json
import re

import pytest
import yaml

from hrmopt.exec import default_config_path, insertion_like, read_log
from hrmopt.cli.exec_cmd import (
    EXIT_FAULT,
    EXIT_INPUT,
    EXIT_OK,
    ProgressPrinter,
    run_exec,
    run_hw_ping,
    run_hw_torque_off,
)
from hrmopt.exec.emulate import Fault
from hrmopt.exec.executor import Progress
from hrmopt.robot import HRM, RobotDescription


class FakeTty(io.StringIO):
    def isatty(self) -> bool:
        return True


@pytest.fixture(scope="module")
def traj_path(tmp_path_factory):
    path = tmp_path_factory.mktemp("cli") / "traj.json"
    # outside the pipe (tip at x <= -0.1 m): the default rest turns torque off
    insertion_like(duration_s=2.0, dt_s=0.04, rail_travel_m=0.015, seed=5, rail_start_m=-0.9).to_json(path)
    return path


@pytest.fixture(scope="module")
def config_path(tmp_path_factory):
    d = yaml.safe_load(default_config_path().read_text())
    d["bus"]["packet_timeout_margin_ms"] = 50.0
    path = tmp_path_factory.mktemp("cfg") / "hw.yaml"
    path.write_text(yaml.safe_dump(d))
    return path


def test_exec_on_emulated_devices_prints_progress_and_summary(traj_path, config_path, tmp_path) -> None:
    out = io.StringIO()
    log = tmp_path / "run.jsonl"
    code = run_exec(traj_path, config_path, emulate=True, log_path=log, time_scale=4.0, out=out)
    text = out.getvalue()
    assert code == EXIT_OK, text
    assert "\r" not in text  # not a terminal: periodic lines
    progress = [line for line in text.splitlines() if "% " in line and "sample" in line]
    assert 3 <= len(progress) <= 8 and progress[-1].lstrip().startswith("100.0%")
    m = re.search(r"tip error \(FK of measured vs commanded q\): mean ([\d.]+) cm, max ([\d.]+) cm", text)
    # the emulated servos carry gravity: centimetres while moving (compensated at rest, line below)
    assert m and 0 < float(m.group(1)) <= float(m.group(2)) < 6.0
    assert re.search(r"compensation: gravity; at rest \(plan - read-back\) per joint \[[-01, ]+\] counts", text), text
    assert "completed: 51/51 samples sent, 51 measured" in text and "faults: none" in text
    summary = read_log(log)[-1]
    assert summary["type"] == "summary"
    assert float(m.group(2)) == pytest.approx(100 * summary["tip_error_max_m"], abs=6e-4)


def test_exec_fault_is_one_line_and_exit_1(traj_path, config_path, tmp_path) -> None:
    out, err = io.StringIO(), io.StringIO()
    code = run_exec(traj_path, config_path, emulate=True, log_path=tmp_path / "f.jsonl", time_scale=4.0,
                    out=out, faults=[Fault("overload", 4, after_writes=10)], err=err)
    text = out.getvalue()
    assert code == EXIT_FAULT
    assert "Traceback" not in text + err.getvalue()
    assert err.getvalue().splitlines() == [
        "hrmopt: error: servo 4 (joint_4): Hardware Error Status 0x20 (overload); torque is off until REBOOT"]
    # the 10th goal SYNC WRITE trips the fault; the start correction's writes (its first goal and its rounds) come first
    start = next(r for r in read_log(tmp_path / "f.jsonl") if r.get("kind") == "start_correction")
    assert f"fault: {9 - 1 - start['rounds']}/51 samples sent" in text, text
    assert "rest: torque_off confirmed, rail stopped" in text


def _one_error_line(err: io.StringIO) -> str:
    lines = err.getvalue().splitlines()
    assert len(lines) == 1 and lines[0].startswith("hrmopt: error: "), lines
    return lines[0]


def test_exec_bad_inputs_exit_2(traj_path, tmp_path) -> None:
    err = io.StringIO()
    assert run_exec(tmp_path / "missing.json", emulate=True, out=io.StringIO(), err=err) == EXIT_INPUT
    assert _one_error_line(err).startswith("hrmopt: error: trajectory file")
    bad_cfg = tmp_path / "bad.yaml"
    bad_cfg.write_text("bus: {baud: 12}\njoints: []\n")
    err = io.StringIO()
    assert run_exec(traj_path, bad_cfg, emulate=True, out=io.StringIO(), err=err) == EXIT_INPUT
    assert _one_error_line(err).startswith("hrmopt: error: bus.baud = 12 is invalid: expected one of ")
    err = io.StringIO()
    assert run_exec(traj_path, time_scale=5.0, out=io.StringIO(), err=err) == EXIT_INPUT  # faster on hardware
    assert "--time-scale" in _one_error_line(err)


@pytest.mark.parametrize(("change", "expected"), [
    ({"time_scale": 0.0}, "--time-scale = 0.0 is invalid: expected a finite number > 0"),
    ({"time_scale": float("nan")}, "--time-scale = nan is invalid"),
    ({"log": "missing-folder/run.jsonl"}, "--log = "),
    ({"period_s": 0.0}, "--period = 0.0 is invalid"),
    ({"joints": 6}, "trajectory joints = 6 is invalid: expected 8 (rail + 8 joints"),
])
def test_exec_argument_errors_are_one_line_exit_2(tmp_path, config_path, change: dict, expected: str) -> None:
    traj = tmp_path / "traj.json"
    robot = HRM.default() if "joints" not in change else HRM(RobotDescription(n_joints=change["joints"]))
    insertion_like(robot, duration_s=1.0, dt_s=0.04, rail_travel_m=0.01, seed=1).to_json(traj)
    log = tmp_path / change.get("log", "run.jsonl")
    out, err = io.StringIO(), io.StringIO()
    code = run_exec(traj, config_path, emulate=True, log_path=log, time_scale=change.get("time_scale", 4.0),
                    out=out, err=err, period_s=change.get("period_s"))
    assert code == EXIT_INPUT
    assert expected in _one_error_line(err)
    assert "Traceback" not in out.getvalue() + err.getvalue()
    assert not log.exists()


def test_hrmopt_main_prints_one_line_on_stderr(tmp_path, capsys) -> None:
    from hrmopt.cli import main

    traj = tmp_path / "t.json"
    insertion_like(HRM(RobotDescription(n_joints=6)), duration_s=1.0, dt_s=0.04, rail_travel_m=0.01).to_json(traj)
    assert main(["exec", str(traj), "--emulate", "--time-scale", "0"]) == EXIT_INPUT
    captured = capsys.readouterr()
    assert captured.err.count("\n") == 1 and captured.err.startswith("hrmopt: error: --time-scale = 0.0")
    assert main(["exec", str(traj), "--emulate", "--log", str(tmp_path / "nope" / "x.jsonl")]) == EXIT_INPUT
    assert capsys.readouterr().err.startswith("hrmopt: error: ")


def test_exec_without_hardware_is_a_one_line_error(traj_path, tmp_path) -> None:
    d = yaml.safe_load(default_config_path().read_text())
    d["bus"]["port"] = str(tmp_path / "ttyUSB9")
    cfg = tmp_path / "hw.yaml"
    cfg.write_text(yaml.safe_dump(d))
    out, err = io.StringIO(), io.StringIO()
    assert run_exec(traj_path, cfg, log_path=tmp_path / "x.jsonl", out=out, err=err) == EXIT_FAULT
    assert _one_error_line(err).startswith(f"hrmopt: error: bus {tmp_path / 'ttyUSB9'}: cannot open serial port")
    assert "Traceback" not in out.getvalue()


def test_hw_ping_lists_ids_models_firmware_errors(config_path) -> None:
    out = io.StringIO()
    assert run_hw_ping(config_path, emulate=True, out=out) == EXIT_OK
    rows = [line.split() for line in out.getvalue().splitlines() if re.match(r"\s+\d\s+joint_", line)]
    assert [r[0] for r in rows] == [str(i) for i in range(1, 9)]
    assert [r[3] for r in rows] == ["XH540-W270"] * 3 + ["XH430-W350"] * 5
    assert all(r[4] in ("(1100)", "(1000)") and r[5] == "52" and r[6] == "0x00" and r[-1] == "ok" for r in rows)
    assert "rail" in out.getvalue() and "position -1.2000 m" in out.getvalue() and "no alarm" in out.getvalue()
    assert out.getvalue().rstrip().endswith("all devices ok")


def test_hw_ping_without_hardware(tmp_path) -> None:
    d = yaml.safe_load(default_config_path().read_text())
    d["bus"]["port"] = str(tmp_path / "nothing")
    cfg = tmp_path / "hw.yaml"
    cfg.write_text(yaml.safe_dump(d))
    err = io.StringIO()
    assert run_hw_ping(cfg, out=io.StringIO(), err=err) == EXIT_FAULT
    assert "cannot open serial port" in _one_error_line(err)


def test_hw_torque_off(config_path) -> None:
    out = io.StringIO()
    assert run_hw_torque_off(config_path, emulate=True, out=out) == EXIT_OK
    text = out.getvalue()
    assert "rail stopped" in text
    assert [line for line in text.splitlines() if line.endswith("torque off")] == \
        [f"servo {i} (joint_{i}): torque off" for i in range(1, 9)]


def test_progress_on_a_terminal_is_one_updating_line() -> None:
    out = FakeTty()
    p = ProgressPrinter(out, refresh_s=0.0)
    for k in range(5):
        p(Progress(k, 5, 0.1 * k, 0.4, 0.001, 0))
    p.finish()
    text = out.getvalue()
    assert text.count("\r") == 5 and text.count("\n") == 1 and "100.0%" in text.split("\r")[-1]


def test_summary_json_is_machine_readable(traj_path, config_path, tmp_path) -> None:
    log = tmp_path / "run.jsonl"
    assert run_exec(traj_path, config_path, emulate=True, log_path=log, time_scale=4.0, out=io.StringIO()) == 0
    lines = log.read_text().splitlines()
    assert all(json.loads(line) for line in lines)
    assert json.loads(lines[-1])["status"] == "completed"


def test_exec_resamples_to_a_command_period(config_path, tmp_path) -> None:
    fine = tmp_path / "fine.json"
    insertion_like(duration_s=2.0, dt_s=0.005, rail_travel_m=0.015, seed=5).to_json(fine)
    out = io.StringIO()
    log = tmp_path / "run.jsonl"
    assert run_exec(fine, config_path, emulate=True, log_path=log, time_scale=4.0, out=out, period_s=0.05) == 0
    assert "41 samples" in out.getvalue()
    samples = [r for r in read_log(log) if r["type"] == "sample"]
    assert len(samples) == 41 and samples[1]["t_s"] == pytest.approx(0.05)
    assert not any(r.get("kind") == "fine_sampling" for r in read_log(log))


def test_exec_runs_a_recorded_10_joint_robot_on_emulated_hardware_fitted_to_it(tmp_path) -> None:
    from hrmopt.robot_file import description_to_dict

    robot = HRM(RobotDescription(n_joints=10, rail_lower_m=-1.3, name="ten"))
    traj = insertion_like(robot, duration_s=2.0, dt_s=0.04, rail_travel_m=0.01, rail_start_m=-1.1, amplitude_rad=0.2,
                          wave_rad=0.05, seed=2)
    traj.meta["robot"] = description_to_dict(robot.description)
    path, log = tmp_path / "ten.json", tmp_path / "ten.jsonl"
    traj.to_json(path)
    out, err = io.StringIO(), io.StringIO()
    assert run_exec(path, emulate=True, log_path=log, time_scale=4.0, out=out, err=err) == EXIT_OK, err.getvalue()
    assert "of ten (10 joints)" in out.getvalue()
    samples = [r for r in read_log(log) if r.get("type") == "sample" and r.get("q_meas") is not None]
    assert len(samples[-1]["q_meas"]) == 11
    final = samples[-1]
    assert abs(final["q_meas"][0] - traj.q[-1, 0]) < 1e-3  # the rail (its travel is the robot's: -1.3 .. 0 m)
    # another robot than the recorded one is refused before anything runs
    other = tmp_path / "eight.yaml"
    HRM.default().save(other)
    err = io.StringIO()
    assert run_exec(path, emulate=True, log_path=tmp_path / "x.jsonl", time_scale=4.0, out=io.StringIO(), err=err,
                    robot_path=str(other)) == EXIT_INPUT
    line = _one_error_line(err)
    assert ("the robot the trajectory was made for (ten, 10 joints; yours differs in its joint count (8), "
            "and first in name: 'hrm' (given) vs 'ten')") in line
    assert not (tmp_path / "x.jsonl").exists()
    # a differing --link-radius is refused too (it would change the capsules the certificate checks)
    err = io.StringIO()
    assert run_exec(path, emulate=True, dry=True, out=io.StringIO(), err=err, link_radius_m=0.05) == EXIT_INPUT
    assert "--link-radius = 0.05 is invalid: expected 0.025 m, the link radius of the robot" in _one_error_line(err)


def test_exec_certifies_the_streamed_trajectory_in_the_recorded_pipe(tmp_path) -> None:
    from hrmopt import Pipe, plan_insertion
    from hrmopt.certificate import certify
    from hrmopt.motion.trajectory import Trajectory

    robot, pipe = HRM.default(), Pipe.load("pipe1")
    traj = plan_insertion(robot, pipe, {"s": 0.55}).insertion.trajectory
    path = tmp_path / "ins.json"
    traj.to_json(path)
    out = io.StringIO()
    assert run_exec(path, emulate=True, time_scale=4.0, out=out, dry=True, period_s=0.02) == EXIT_OK
    streamed = Trajectory.from_json(path).resample(0.02)
    expected = certify(robot, pipe, streamed.q, streamed.t_s).min_clearance_m
    match = re.search(r"certified clearance of the streamed trajectory in pipe1: ([-\d.]+) mm", out.getvalue())
    assert match and abs(float(match.group(1)) - expected * 1e3) < 0.006 and expected > 0
    # the same motion recorded in a pipe 3 cm narrower collides: stopped before anything is sent (exit 3)
    narrow = {**pipe.to_dict(), "radius": pipe.radius_m - 0.03}
    traj.meta["pipe"] = narrow
    traj.to_json(path)
    err, log = io.StringIO(), tmp_path / "n.jsonl"
    assert run_exec(path, emulate=True, time_scale=4.0, out=io.StringIO(), err=err, log_path=log) == 3
    line = _one_error_line(err)
    assert "streamed trajectory clearance [m] is -0.02" in line and "the planned motion itself collides" in line
    assert not log.exists()


@pytest.fixture(scope="module")
def insertion_path(tmp_path_factory):
    from hrmopt import Pipe, plan_insertion

    path = tmp_path_factory.mktemp("ins") / "ins.json"
    plan_insertion(HRM.default(), Pipe.load("pipe1"), {"s": 0.65}).insertion.trajectory.resample(0.05).to_json(path)
    return path


def test_exec_judges_what_the_loaded_arm_did(insertion_path, tmp_path) -> None:
    """Compensated: the read-back arm is certified clear (exit 0). Uncompensated: it sags past the arm
    tolerance (exit 4, with the way out in the message); with the tolerance widened it completes, but
    its read-back configurations are certified to leave the pipe: exit 3, never a silent success."""
    out, err = io.StringIO(), io.StringIO()
    assert run_exec(insertion_path, emulate=True, time_scale=5.0, out=out, err=err,
                    log_path=tmp_path / "on.jsonl") == EXIT_OK, err.getvalue()
    m = re.search(r"certified clearance of the read-back arm in pipe1 \(link \d+ at t = [\d.]+ s\): ([-\d.]+) mm",
                  out.getvalue())
    assert m and float(m.group(1)) > 5.0
    err = io.StringIO()
    assert run_exec(insertion_path, emulate=True, time_scale=5.0, out=io.StringIO(), err=err, compensation="off",
                    log_path=tmp_path / "off.jsonl") == EXIT_FAULT
    assert "use --compensation gravity, or widen the tolerance with --arm-tolerance" in _one_error_line(err)
    out, err = io.StringIO(), io.StringIO()
    assert run_exec(insertion_path, emulate=True, time_scale=5.0, out=out, err=err, compensation="off",
                    arm_tolerance_rad=0.15, log_path=tmp_path / "wide.jsonl") == 3
    assert "completed:" in out.getvalue()
    line = _one_error_line(err)
    assert line.startswith("hrmopt: error: read-back arm clearance [m] is -0.0") and "left the free space" in line
    err = io.StringIO()
    assert run_exec(insertion_path, emulate=True, out=io.StringIO(), err=err, arm_tolerance_rad=3.0) == EXIT_INPUT
    assert "--arm-tolerance = 3.0 is invalid" in _one_error_line(err)
