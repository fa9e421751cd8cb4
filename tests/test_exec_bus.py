"""The real bus, emulated: wire time and cycle time, servo settings, stale packets, homing,
rail streaming and its communication timeout, the timing log and the dry run."""

from __future__ import annotations

import io
import time

import numpy as np
import pytest

from hrmopt.errors import HardwareError, InputError
from hrmopt.exec import Arm, Executor, HardwareConfig, Rail, RailAlarmError, insertion_like, load_hardware_config
from hrmopt.exec import control_table as ct
from hrmopt.exec.bus_timing import cycle_time
from hrmopt.cli.exec_cmd import EXIT_INPUT, EXIT_OK, run_exec, run_hw_home
from hrmopt.exec.emulate import KINEMATIC, Fault, emulated_hardware
from hrmopt.exec.emulate.modbus_rail import COMM_TIMEOUT_ALARM
from hrmopt.exec.log import read_log
from hrmopt.exec.units import m_s_to_rpm
from hrmopt.robot import HRM


def make_config(baud: int = 1_000_000, **rail: object) -> HardwareConfig:
    d = load_hardware_config().to_dict()
    d["bus"].update(baud=baud, packet_timeout_margin_ms=50.0)
    d["rail"].update(timeout_s=0.2, **rail)
    return HardwareConfig.from_dict(d)


@pytest.fixture(scope="module")
def hrm() -> HRM:
    return HRM.default()


# ---------------------------------------------------------------- 1. bus time
def test_cycle_time_model_matches_the_hand_count() -> None:
    # SYNC WRITE 54 B; SYNC READ of 4 B: 22 + 8 x 15; of 1 B: 22 + 8 x 12  -> 314 B with position only.
    c = cycle_time(8, 57600, 0.0005, 1.0, 115200)
    assert c.dxl_bytes == 54 + (22 + 8 * 21) + (22 + 8 * 12) == 362  # feedback block is 10 B (current, vel, pos)
    assert c.dxl_status_packets == 16
    assert c.dxl_wire_s == pytest.approx(362 * 10 / 57600 + 16 * 0.0005)
    assert c.rail_bytes == 65
    assert c.rail_wire_s == pytest.approx((65 + 3 * 3.5) * 10 / 115200 + 3 * 0.0005)
    fast = cycle_time(8, 1_000_000, 0.0, 1.0, 115200)
    assert 0.010 < fast.total_s < 0.020 < c.total_s


@pytest.mark.parametrize("baud", [57600, 1_000_000])
def test_emulated_transactions_take_the_computed_wire_time(baud: int) -> None:
    cfg = make_config(baud)
    c = cycle_time(8, baud, 0.0, 0.0, cfg.rail.baud)
    write_s = 54 * 10 / baud
    read_s = (22 + 8 * 21) * 10 / baud  # the feedback SYNC READ: instruction + 8 status packets
    with emulated_hardware(cfg) as hw:  # real time: no time scale
        arm = Arm(hw.config.bus, hw.config.joints).open()
        arm.setup()  # Return Delay Time -> 0
        assert all(hw.bus.servo(i).get(ct.ADDR_RETURN_DELAY_TIME, 1) == 0 for i in range(1, 9))
        times = []
        for _ in range(15):
            t0 = time.perf_counter()
            arm.sync_write_goal_counts(arm.last_feedback.position_counts if arm.last_feedback else [2048] * 8)
            arm.read_feedback()
            times.append(time.perf_counter() - t0)
        arm.close()
    measured = float(np.median(times))
    # the emulator serialises the bus: write then read, each at 10 bits a byte
    assert write_s + read_s <= measured + 2e-4
    assert measured < write_s + read_s + 0.004  # host and pty overhead, generous on a loaded machine
    assert c.dxl_bytes == 54 + 190 + 118


def test_default_return_delay_costs_what_the_manual_says() -> None:
    cfg = make_config(57600)
    with emulated_hardware(cfg) as hw:
        arm = Arm(hw.config.bus, hw.config.joints).open()
        assert hw.bus.servo(1).get(ct.ADDR_RETURN_DELAY_TIME, 1) == 250  # factory default, 500 us
        arm.preflight()  # read-only: the delay stays
        slow = _median_read_s(arm)
        arm.setup()
        fast = _median_read_s(arm)
        arm.close()
    assert slow - fast == pytest.approx(8 * 0.0005, abs=0.0015)


def _median_read_s(arm: Arm, n: int = 11) -> float:
    times = []
    for _ in range(n):
        t0 = time.perf_counter()
        arm.read_feedback()
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


def test_57600_baud_cannot_sustain_10_ms_and_is_refused_with_nothing_sent(hrm: HRM, tmp_path) -> None:
    cfg = make_config(57600)
    traj = insertion_like(hrm, duration_s=3.0, dt_s=0.01, rail_travel_m=0.005, amplitude_rad=0.1, wave_rad=0.0, seed=3)
    with emulated_hardware(cfg, initial_q=traj.q_start) as hw:
        ex = Executor(hw.config)
        assert 0.062 < ex.cycle_time().total_s < 0.075  # 54.5 ms Dynamixel (RDT 0) + 8 ms rail + latency
        with pytest.raises(InputError) as info:
            ex.run(traj)
        assert info.value.field == "trajectory sample period"
        assert hw.bus.records == [] and hw.rail.records == []  # not even a PING
    cfg_path = tmp_path / "hw.yaml"
    cfg_path.write_text(__import__("yaml").safe_dump(cfg.to_dict()))
    traj_path = tmp_path / "t.json"
    traj.to_json(traj_path)
    err = io.StringIO()
    assert run_exec(traj_path, cfg_path, emulate=True, out=io.StringIO(), err=err,
                    log_path=tmp_path / "r.jsonl") == EXIT_INPUT
    assert err.getvalue().count("\n") == 1 and "resample it (hrmopt exec --period S)" in err.getvalue()


def test_57600_baud_run_at_a_sustainable_period(hrm: HRM, tmp_path) -> None:
    cfg = make_config(57600)
    traj = insertion_like(hrm, duration_s=3.2, dt_s=0.08, rail_travel_m=0.005, amplitude_rad=0.1, wave_rad=0.0, seed=3)
    with emulated_hardware(cfg, initial_q=traj.q_start) as hw:
        result = Executor(hw.config, log_path=tmp_path / "r.jsonl").run(traj)
    assert result.ok, result.error
    assert result.overruns == 0
    assert result.period_p50_s == pytest.approx(0.08, abs=0.01)
    assert result.cycle_time_s == pytest.approx(Executor(cfg).cycle_time().total_s)


# ---------------------------------------------------------------- 2. settings
@pytest.mark.parametrize(("address", "size", "value", "expected"), [
    (ct.ADDR_DRIVE_MODE, 1, 0x04, "Drive Mode (address 10) is 0x04 (time-based profile (Profile Velocity becomes "
                                  "a duration: no speed cap)), expected 0x00"),
    (ct.ADDR_DRIVE_MODE, 1, 0x08, "Drive Mode (address 10) is 0x08 (torque on by goal update"),
    (ct.ADDR_DRIVE_MODE, 1, 0x01, "Drive Mode (address 10) is 0x01 (reverse mode"),
    (ct.ADDR_HOMING_OFFSET, 4, 100, "Homing Offset (address 20) is 100 counts, expected 0"),
    (ct.ADDR_MIN_POSITION_LIMIT, 4, 1500, "Min/Max Position Limit (addresses 52/48) are [1500, 4095]"),
])
def test_eeprom_item_the_driver_relies_on_is_named_with_found_and_expected(address: int, size: int, value: int,
                                                                          expected: str) -> None:
    with emulated_hardware(make_config(), time_scale=10.0) as hw:
        hw.bus.poke(6, address, size, value)
        arm = Arm(hw.config.bus, hw.config.joints).open()
        with pytest.raises(HardwareError) as info:
            arm.setup()
        arm.close()
        assert info.value.device == "servo 6 (joint_6)"
        assert str(info.value).startswith(f"servo 6 (joint_6): {expected}") and "\n" not in str(info.value)
        assert hw.bus.goal_writes() == []


def test_time_based_profile_would_lose_the_speed_cap() -> None:
    # what the Drive Mode check prevents: with bit 2 set the emulated servo ignores Profile Velocity
    with emulated_hardware(make_config(), time_scale=10.0) as hw:
        arm = Arm(hw.config.bus, hw.config.joints).open()
        arm.setup()
        hw.bus.poke(2, ct.ADDR_DRIVE_MODE, 1, 0x04)
        assert hw.bus.servo(2).max_speed_counts_s() > 1.3 * hw.bus.servo(1).max_speed_counts_s()
        hw.bus.poke(3, ct.ADDR_DRIVE_MODE, 1, 0x08)
        arm.sync_write_goal_counts([2048] * 8)  # torque is off everywhere ...
        arm.read_feedback()
        assert hw.bus.servo(3).torque_enabled and not hw.bus.servo(4).torque_enabled  # ... but not on servo 3
        arm.close()


def test_status_return_level_is_restored_and_return_delay_zeroed() -> None:
    with emulated_hardware(make_config(), time_scale=10.0) as hw:
        hw.bus.poke(2, ct.ADDR_STATUS_RETURN_LEVEL, 1, 1)  # READ answered, WRITE not
        hw.bus.poke(5, ct.ADDR_STATUS_RETURN_LEVEL, 1, 0)  # PING only
        arm = Arm(hw.config.bus, hw.config.joints).open()
        arm.setup()
        arm.close()
        assert [hw.bus.servo(i).status_return_level for i in range(1, 9)] == [2] * 8
        assert [hw.bus.servo(i).get(ct.ADDR_RETURN_DELAY_TIME, 1) for i in range(1, 9)] == [0] * 8


# ---------------------------------------------------------------- 3. stale packets
@pytest.mark.parametrize("delay_s", [0.02, 0.05, 0.09, 0.15])
def test_late_status_packets_never_produce_a_false_fault(delay_s: float) -> None:
    """20 trials (4 delays x 5): servo 3 answers one read late, past its timeout; the late reply is
    drained by the resynchronisation or lands in a later transaction, and is never a fault."""
    cfg = HardwareConfig.from_dict({**make_config().to_dict(), "bus": {**make_config().to_dict()["bus"],
                                                                        "packet_timeout_margin_ms": 10.0}})
    with emulated_hardware(cfg, physics=KINEMATIC) as hw:  # a resting arm: any wrong position shows
        arm = Arm(hw.config.bus, hw.config.joints).open()
        arm.setup()
        arm.enable_torque()  # Torque Enable = 1: read as Hardware Error Status it would be "input voltage error"
        truth = [hw.bus.servo(i).present_counts for i in range(1, 9)]
        for _ in range(5):
            hw.bus.make_late(3, 1, delay_s)
            torque = arm.read(3, ct.ADDR_TORQUE_ENABLE, 1)
            # a reply late by less than timeout + quiet window is drained; a later one may be taken
            # for the next 1-byte read of that servo (Protocol 2.0 status packets carry no address)
            assert torque == 1 or delay_s > 0.03
            arm.check_hardware_errors()  # must not raise
            assert arm.read_hardware_error(3) == 0
            assert list(arm.read_feedback().position_counts) == truth
            hw.bus.make_late(3, 1, delay_s)
            # the SYNC READ itself is unconfirmed: a stale 1-byte reply (the Torque Enable = 1 above, when the
            # host runs slowly) may land in it; what must hold is that no fault is reported from it
            errors = arm.sync_read_hardware_errors()
            assert set(errors) == set(range(1, 9)) and all(v in (0, 1) for v in errors.values())
            for dxl_id in [i for i, v in errors.items() if v]:
                assert arm.read_hardware_error(dxl_id) == 0  # the confirming read
            arm.check_hardware_errors()  # must not raise
            assert list(arm.read_feedback().position_counts) == truth  # a 1-byte reply is never a position
        assert arm.comm_errors >= 5
        arm.close()


def test_a_real_fault_is_still_reported_after_confirmation() -> None:
    with emulated_hardware(make_config(), time_scale=10.0) as hw:
        arm = Arm(hw.config.bus, hw.config.joints).open()
        arm.setup()
        hw.bus.trip(7, 1 << 2)
        with pytest.raises(HardwareError, match="servo 7 .*overheating"):
            arm.check_hardware_errors()
        arm.close()


# ---------------------------------------------------------------- 4. homing
def test_unhomed_rail_is_refused(hrm: HRM) -> None:
    traj = insertion_like(hrm, duration_s=2.0, dt_s=0.04, rail_travel_m=0.005, amplitude_rad=0.2, seed=4)
    with emulated_hardware(make_config(), time_scale=5.0, initial_q=traj.q_start, rail_homed=False) as hw:
        with pytest.raises(HardwareError) as info:
            Executor(hw.config, time_scale=5.0).run(traj)
        assert info.value.device == "rail" and "not homed" in info.value.fault and "hrmopt hw home" in info.value.fault
        assert hw.bus.goal_writes() == [] and hw.rail.move_records() == []


def test_home_waits_for_completion() -> None:
    q0 = np.r_[-1.2 + 0.02, np.zeros(8)]  # 2 cm from home: 0.4 s at 0.05 m/s
    with emulated_hardware(make_config(), time_scale=2.0, initial_q=q0, rail_homed=False) as hw:
        rail = Rail(hw.config.rail).open()
        assert not rail.status().homed
        rail.enable()
        t0 = time.perf_counter()
        status = rail.home(time_scale=2.0, poll_s=0.01)
        assert status.homed and not status.running
        assert (time.perf_counter() - t0) * 2.0 >= 0.4 - 0.05
        assert rail.position_m() == pytest.approx(-1.2)
        hw.rail.set_position_m(-1.0)  # far: 4 s
        with pytest.raises(HardwareError, match="homing not complete after 0.5 s"):
            rail.home(timeout_s=0.5, time_scale=2.0, poll_s=0.01)
        assert not hw.rail.running  # stopped on timeout
        rail.close()


def test_hw_home_command(capsys) -> None:
    out = io.StringIO()
    assert run_hw_home(emulate=True, out=out) == EXIT_OK
    lines = out.getvalue().splitlines()
    assert lines[0].startswith("rail ") and "homing from -1.1500 m" in lines[0]
    assert lines[1].startswith("rail homed in ") and "position -1.2000 m" in lines[1]


# ---------------------------------------------------------------- 5. rail streaming
def test_rail_moves_at_the_trajectory_speed(hrm: HRM, tmp_path) -> None:
    traj = insertion_like(hrm, duration_s=3.0, dt_s=0.04, rail_travel_m=0.02, amplitude_rad=0.2, seed=5)
    cfg = make_config()
    with emulated_hardware(cfg, time_scale=4.0, initial_q=traj.q_start) as hw:
        result = Executor(hw.config, log_path=tmp_path / "r.jsonl", time_scale=4.0).run(traj)
        moves = hw.rail.move_records()
    assert result.ok, result.error
    rpms = np.array([m.values[3] for m in moves])
    speeds = np.abs(np.diff(traj.q[:, 0])) / 0.04
    expected = np.maximum(1, np.floor([m_s_to_rpm(v, cfg.rail.steps_per_m, cfg.rail.steps_per_rev) + 1e-9
                                       for v in speeds[speeds * 0.04 > 0.5 / cfg.rail.steps_per_m]]))
    assert rpms.max() < 600  # never the speed limit: the trajectory peaks at 1.875 x 0.02 m / 1.2 s = 31 mm/s
    assert len(rpms) == len(expected) and np.all(np.abs(rpms - expected) <= 1)
    assert result.rail_error_max_m < 2e-3


def test_lost_rail_link_stops_the_rail_by_its_communication_timeout(hrm: HRM) -> None:
    traj = insertion_like(hrm, duration_s=4.0, dt_s=0.04, amplitude_rad=0.2, wave_rad=0.05, seed=6)
    with emulated_hardware(make_config(), time_scale=3.0, initial_q=traj.q_start,
                           faults=[Fault("rail_disconnect", after_writes=12)]) as hw:
        result = Executor(hw.config, time_scale=3.0).run(traj)
        assert result.error_type == "CommunicationError" and result.error_device == "rail"
        assert hw.rail.comm_timeout_ms == hw.config.rail.comm_timeout_ms == 3000  # 1 s stretched by the time scale
        assert hw.rail.enabled  # the stop never reached the drive
        deadline = time.perf_counter() + 4.0
        while hw.rail.alarm_code == 0 and time.perf_counter() < deadline:
            time.sleep(0.02)
        assert hw.rail.alarm_code == COMM_TIMEOUT_ALARM and not hw.rail.running


def test_communication_timeout_stops_a_moving_rail() -> None:
    with emulated_hardware(make_config(), time_scale=4.0) as hw:
        rail = Rail(hw.config.rail).open()
        rail.enable()
        rail.set_comm_timeout(200)
        rail.move_to(-1.0, velocity_m_s=0.01)  # 0.2 m at 10 mm/s: 20 s if nothing stopped it
        time.sleep(1.0 / 4.0)  # the host goes silent for 1 s (simulated)
        assert hw.rail.alarm_code == COMM_TIMEOUT_ALARM and not hw.rail.running
        stopped_at = hw.rail.position_m()
        assert -1.2 + 0.001 < stopped_at < -1.2 + 0.004  # ~0.2 s of motion at 10 mm/s, then stopped
        time.sleep(0.2)
        assert hw.rail.position_m() == stopped_at
        rail.close()


def test_comm_timeout_is_cleared_after_a_clean_run(hrm: HRM) -> None:
    traj = insertion_like(hrm, duration_s=2.0, dt_s=0.04, rail_travel_m=0.005, amplitude_rad=0.2, seed=7)
    with emulated_hardware(make_config(), time_scale=4.0, initial_q=traj.q_start) as hw:
        assert Executor(hw.config, time_scale=4.0).run(traj).ok
        assert hw.rail.comm_timeout_ms == 0
        time.sleep(1.5 / 4.0)
        assert hw.rail.alarm_code == 0
        with pytest.raises(RailAlarmError):  # and the alarm does fire when armed and silent
            rail = Rail(hw.config.rail).open()
            rail.set_comm_timeout(100)
            time.sleep(0.2 / 4.0 + 0.05)
            rail.check_alarm()
        rail.close()


# ---------------------------------------------------------------- 6. timing log
def test_log_has_wall_time_counts_current_and_rail_and_the_result_jitter(hrm: HRM, tmp_path) -> None:
    traj = insertion_like(hrm, duration_s=2.0, dt_s=0.04, rail_travel_m=0.01, seed=8)
    log_path = tmp_path / "r.jsonl"
    with emulated_hardware(make_config(), time_scale=2.0, initial_q=traj.q_start) as hw:
        result = Executor(hw.config, log_path=log_path, time_scale=2.0).run(traj)
        final = [hw.bus.servo(i).present_counts for i in range(1, 9)]
    assert result.ok
    samples = [r for r in read_log(log_path) if r["type"] == "sample"]
    t_wall = np.array([s["t_wall_s"] for s in samples])
    assert np.all(np.diff(t_wall) > 0) and t_wall[0] >= 0
    assert np.median(np.diff(t_wall)) == pytest.approx(0.04 / 2.0, abs=0.005)
    for s in samples:
        assert len(s["goal_counts"]) == len(s["present_counts"]) == len(s["current_mA"]) == 8
        assert s["rail_cmd_m"] == s["q_cmd"][0] and s["rail_m"] == s["q_meas"][0]
        assert s["current_mA"] == [round(c * 2.69, 2) for c in s["current_raw"]]
    # the arm holds (inside the pipe) after the read-back correction at rest, which the log records last
    rest = next(r for r in read_log(log_path) if r.get("kind") == "rest_correction")
    assert rest["present_counts"] == final and result.final_error_counts == tuple(rest["error_counts"])
    assert max(abs(a - b) for a, b in zip(samples[-1]["present_counts"], final, strict=True)) <= 20
    assert 0 < result.period_p50_s <= result.period_p99_s
    assert result.jitter_p50_s <= result.jitter_p99_s < 0.1  # generous: the machine may be loaded
    summary = read_log(log_path)[-1]
    assert summary["period_p99_s"] == pytest.approx(result.period_p99_s)


# ---------------------------------------------------------------- 7. dry run
def test_dry_run_prints_what_would_be_sent_and_sends_no_goal(hrm: HRM, tmp_path) -> None:
    traj = insertion_like(hrm, duration_s=2.0, dt_s=0.04, rail_travel_m=0.005, amplitude_rad=0.2, seed=9)
    traj_path = tmp_path / "t.json"
    traj.to_json(traj_path)
    out = io.StringIO()
    assert run_exec(traj_path, emulate=True, time_scale=4.0, out=out, dry=True, log_path=tmp_path / "x.jsonl") == 0
    text = out.getvalue()
    assert "pre-flight passed; 51 cycles, cycle 15.7 ms" in text
    assert "dry run: no torque enabled, no goal sent" in text and not (tmp_path / "x.jsonl").exists()
    rows = [line.split() for line in text.splitlines() if line.strip()[:2].strip().isdigit()]
    assert [int(r[0]) for r in rows] == [0, 1, 2, 3, 4, 46, 47, 48, 49, 50]
    assert [int(x) for x in rows[0][2:10]] == [2048] * 8
    from hrmopt.exec.dry_run import dry_run

    with emulated_hardware(make_config(), time_scale=4.0, initial_q=traj.q_start) as hw:
        plan = dry_run(Executor(hw.config, time_scale=4.0), traj)
        assert hw.bus.goal_writes() == [] and hw.rail.move_records() == []
        assert not any(hw.bus.servo(i).torque_enabled for i in range(1, 9)) and not hw.rail.enabled
    assert len(plan.commands) == 51 and plan.commands[-1].goal_counts == [2048] * 8
    assert all(c.rail_rpm < 600 for c in plan.commands)
