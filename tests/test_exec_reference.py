"""The six reference insertions (pipe1/pipe2 at s = 0.55/0.65/0.75, DESIGN section 3),
planned with the SCA and executed on the emulated robot; tip errors from FK of the
read-back angles, as in the paper's Table 3. The emulated servos carry gravity (true
parameters drawn from seed 0, unknown to the compensator) and the executor compensates
(the default): at rest the read-back configuration is the plan within one count."""

from __future__ import annotations

import numpy as np
import pytest

from hrmopt.exec import Executor, HardwareConfig, load_hardware_config, read_log
from hrmopt.exec.emulate import emulated_hardware
from hrmopt.exec.units import RAD_PER_COUNT
from hrmopt.robot import HRM

crawl = pytest.importorskip("hrmopt.crawl")
pipe_mod = pytest.importorskip("hrmopt.pipe")
if not hasattr(crawl, "crawl_in") or not hasattr(crawl, "plan_insertion"):
    pytest.skip("hrmopt.crawl has no crawl_in / plan_insertion yet", allow_module_level=True)

SCALE = 5.0  # 10x starved the emulator process on this 2-core machine (missed status packets)
PERIOD_S = 0.1  # command period on the bus: the planner samples far more finely


@pytest.fixture(scope="module")
def hrm() -> HRM:
    return HRM.default()


@pytest.fixture(scope="module")
def config() -> HardwareConfig:
    d = load_hardware_config().to_dict()
    d["bus"]["packet_timeout_margin_ms"] = 50.0
    d["rail"]["timeout_s"] = 0.2
    return HardwareConfig.from_dict(d)


@pytest.mark.parametrize("pipe_name", ["pipe1", "pipe2"])
@pytest.mark.parametrize("s", [0.55, 0.65, 0.75])
def test_reference_insertion_on_the_emulated_robot(hrm: HRM, config: HardwareConfig, tmp_path,
                                                   pipe_name: str, s: float) -> None:
    pipe = pipe_mod.Pipe.load(pipe_name)
    plan = crawl.plan_insertion(hrm, pipe, {"s": s}, options=crawl.CrawlOptions(verify=False))
    assert plan.configuration.success
    traj = plan.insertion.trajectory.resample(PERIOD_S)
    log_path = tmp_path / "run.jsonl"
    with emulated_hardware(config, time_scale=SCALE, initial_q=traj.q_start) as hw:
        result = Executor(hw.config, hrm, log_path=log_path, time_scale=SCALE).run(traj)
    assert result.ok, result.error
    assert result.samples_measured == traj.n_samples
    samples = [r for r in read_log(log_path) if r["type"] == "sample"]
    q_cmd = np.array([r["q_cmd"] for r in samples])
    q_meas = np.array([r["q_meas"] for r in samples])
    assert np.allclose(q_cmd, traj.q)
    # the end of the insertion: after the read-back correction at rest, the loaded arm is on the plan
    rest = next(r for r in read_log(log_path) if r.get("kind") == "rest_correction")
    q_rest = np.asarray(rest["q_meas"])
    assert result.compensation == "gravity" and result.rest_converged and max(map(abs, rest["error_counts"])) <= 1
    assert np.max(np.abs(q_rest[1:] - traj.q[-1, 1:])) <= 1.5 * RAD_PER_COUNT + 1e-9  # 1 count + rounding
    assert abs(q_rest[0] - traj.q[-1, 0]) < 3e-3
    assert np.linalg.norm(hrm.tip_position(np.r_[traj.q[-1, 0], q_rest[1:]]) - hrm.tip_position(traj.q[-1])) < 1e-3
    # tip errors are FK(read-back) vs FK(commanded) on every sample
    tips = np.array([np.linalg.norm(hrm.tip_position(m) - hrm.tip_position(c)) for m, c in zip(q_meas, q_cmd,
                                                                                              strict=True)])
    assert result.tip_error_mean_m == pytest.approx(tips.mean())
    assert result.tip_error_max_m == pytest.approx(tips.max())
    # while crawling at the rail's top speed the loaded servos lag (first order, ~50 ms) and the
    # nominal model misses the true masses: centimetres, as the paper's Fig. 8/9 (max < 2 cm there)
    print(f"tip error mean {result.tip_error_mean_m * 100:.2f} cm, max {result.tip_error_max_m * 100:.2f} cm")
    assert 0.002 < result.tip_error_max_m < 0.05
    target = pipe.point(s) if hasattr(pipe, "point") else None
    if target is not None:
        assert np.linalg.norm(hrm.tip_position(q_rest) - np.asarray(target)) < 5e-3
