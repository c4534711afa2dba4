"""The simulation profiles: the ideal world bit-identical to the bridge before profiles existed (fixture recorded
from that code), the realistic profile's models against closed forms (IMU noise and filters, mocap latency,
ESC curve, servo gains and readout, gimbal gain identification, Dryden turbulence, wind drag), its per-seed
draws and determinism, and the CLI's validation."""
import hashlib
import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import yaml
from scipy import signal, stats

from params.robot_description import load_description
from sim_bridge.codec import FrameEncoder
from sim_bridge.hardware import EscThrustMap, duty_to_thrust, thrust_to_duty
from sim_bridge.profiles import (
    PROFILE_DIR,
    SCHEMA,
    ProfileError,
    body_names,
    draw_robot,
    load_profile,
    parse_profile,
    servo_physics,
)
from sim_bridge.realism import EscCurve, ServoReadout
from sim_bridge.sensors import BoardImu, MocapModel, SensorConfig
from sim_bridge.servo_id import fit_second_order, identify_gimbal_gains, second_order_step, simulate_step
from sim_bridge.simulator import SimConfig, Simulator
from sim_bridge.wind import (
    AIR_DENSITY,
    DrydenTurbulence,
    WindConfig,
    WindModel,
    dryden_psd,
    dryden_scales,
    link_drag_areas,
    parse_wind,
)
from tools.cli import main as dragon

DESC = load_description()
REAL = load_profile("realistic")
FIXTURE = Path(__file__).parent / "fixtures" / "ideal_frames.json"
# the quad description's gimbal gains before they were identified (the world the fixture was recorded in)
OLD_GIMBAL = dict(kp_roll=225.0, kd_roll=21.0, kp_pitch=400.0, kd_pitch=28.0)


def frames_digest(sim, n=60) -> str:
    """SHA-256 over the encoded frames (and servo velocities) of a fixed command sequence."""
    enc, h = FrameEncoder(), hashlib.sha256()
    q = sim.backend.servo_angles()
    h.update(enc.encode(sim.last_frame))
    for k in range(n):
        duty = thrust_to_duty(np.full(sim.n_fans, 9.0 + 0.02 * k), 22.8, sim.desc.esc, sim.thrust_map.voltage_blend)
        f = sim.step(sim.command_from_physical(duty, q + 0.01 * np.sin(0.1 * k)))
        h.update(enc.encode(f))
        h.update(np.asarray(f.servo.velocity, dtype=float).tobytes())
    return h.hexdigest()


def old_description():
    return replace(DESC, gimbal_servo=replace(DESC.gimbal_servo, **OLD_GIMBAL))


# ------------------------------------------------------------------------------------------------ ideal world
@pytest.mark.parametrize("case", sorted(json.loads(FIXTURE.read_text())))
def test_ideal_profile_is_bit_identical_to_the_bridge_before_profiles(case):
    ref = json.loads(FIXTURE.read_text())[case]
    cfg = SimConfig(**{k: tuple(v) if isinstance(v, list) else v for k, v in ref["config"].items()})
    # the bridge then inverted the firmware's nearest-table ESC map (ESC_V_BLEND 0; the blend came later)
    cfg = replace(cfg, esc_voltage_blend=False)
    if ref["scene"] in ("box", "cylinder"):  # the grasp scenes' contact solver settings came later (issue 13)
        cfg = replace(cfg, scene=replace(cfg.scene, grasp_elliptic_cone=False))
    sim = Simulator(old_description(), ref["scene"], cfg, seed=ref["seed"])
    assert frames_digest(sim) == ref["sha256"]


def test_cli_profile_ideal_builds_the_same_world(tmp_path):
    from tools.cli import build_parser
    from tools.cmd_sim import build_simulator
    raw = yaml.safe_load((Path(__file__).parents[1] / "params" / "robots" / "dragon_quad.yaml").read_text())
    raw["gimbal_servo"].update(OLD_GIMBAL)
    robot = tmp_path / "old.yaml"
    robot.write_text(yaml.safe_dump(raw))
    args = build_parser().parse_args(["sim", "--profile", "ideal", "--lockstep", "--robot", str(robot), "--seed", "0",
                                      "--esc-nearest"])
    ref = json.loads(FIXTURE.read_text())["empty_seed0"]
    assert frames_digest(build_simulator(args)) == ref["sha256"]


# ------------------------------------------------------------------------------------------------ profiles
def test_every_figure_of_the_realistic_profile_has_a_source():
    rows = REAL.table()
    assert len(rows) == sum(len(v) for v in SCHEMA.values())
    assert all(isinstance(v, float) and len(src) > 10 for _, v, src in rows)


@pytest.mark.parametrize("name, message", [("nope", "unknown profile 'nope'"), ("missing.yaml", "no such file")])
def test_bad_profile_names_are_one_clear_error(name, message):
    with pytest.raises(ProfileError, match=message):
        load_profile(name)


def test_bad_profile_files_are_rejected_with_the_key():
    raw = yaml.safe_load((PROFILE_DIR / "realistic.yaml").read_text())
    bad = json.loads(json.dumps(raw))
    bad["imu"]["gyro_lpf_hz"]["value"] = -1.0
    with pytest.raises(ProfileError, match=r"imu.gyro_lpf_hz=-1.0 is invalid"):
        parse_profile(bad, "x.yaml")
    bad = json.loads(json.dumps(raw))
    bad["mocap"]["latency_s"]["source"] = " "
    with pytest.raises(ProfileError, match="mocap.latency_s: every figure needs a non-empty source"):
        parse_profile(bad, "x.yaml")
    bad = json.loads(json.dumps(raw))
    bad["rotor"]["spin"] = {"value": 1, "source": "x"}
    with pytest.raises(ProfileError, match="unknown key"):
        parse_profile(bad, "x.yaml")
    bad = json.loads(json.dumps(raw))
    del bad["body"]
    with pytest.raises(ProfileError, match="section 'body' missing"):
        parse_profile(bad, "x.yaml")


def test_cli_rejects_a_bad_profile_and_wind(tmp_path, capsys):
    assert dragon(["sim", "--profile", "nope", "--port", "0", "--control-port", "0"]) == 2
    assert "unknown profile 'nope'" in capsys.readouterr().err
    f = tmp_path / "p.yaml"
    f.write_text("name: [\n")
    assert dragon(["sim", "--profile", str(f), "--port", "0", "--control-port", "0"]) == 2
    assert "cannot read it as YAML" in capsys.readouterr().err
    assert dragon(["sim", "--wind", "3:x", "--port", "0", "--control-port", "0"]) == 2
    assert "expected SPEED[:DIR_DEG]" in capsys.readouterr().err
    assert dragon(["sim", "--turbulence", "light", "--port", "0", "--control-port", "0"]) == 2
    assert "turbulence needs a steady wind" in capsys.readouterr().err


def test_profile_file_of_the_same_schema_is_used(tmp_path):
    raw = yaml.safe_load((PROFILE_DIR / "realistic.yaml").read_text())
    raw["name"] = "mine"
    raw["body"]["mass_sigma"]["value"] = 0.0
    f = tmp_path / "mine.yaml"
    f.write_text(yaml.safe_dump(raw))
    p = load_profile(str(f))
    assert p.name == "mine" and p.origin == str(f) and p["body"]["mass_sigma"] == 0.0


# ------------------------------------------------------------------------------------------------ draws
def test_draws_are_per_body_and_move_the_cog():
    sim_i = Simulator(DESC, "empty", SimConfig(), seed=4)
    sim_r = Simulator(DESC, "empty", SimConfig(profile=REAL), seed=4)
    mi, mr = sim_i.built.model, sim_r.built.model
    ratios = [mr.body(n).mass[0] / mi.body(n).mass[0] for n in body_names(DESC)]
    assert np.std(ratios) > 0.005  # not one uniform scale factor
    own = {}  # the description's mass of each drawn body (fans, balls are fused into theirs at compile time)
    for i, link in enumerate(DESC.links):
        own[link.name] = link.body.mass
        own[f"gimbal{i + 1}_roll"], own[f"gimbal{i + 1}_pitch"] = link.gimbal.roll_module.mass, \
            link.gimbal.pitch_module.mass
    for j in DESC.joints:
        own[f"inter_{j.name}"] = j.inter_joint.mass
    for n, (mf, dcom, inf) in sim_r.draws.body_errors.items():
        assert mr.body(n).mass[0] - mi.body(n).mass[0] == pytest.approx((mf - 1.0) * own[n], abs=1e-12)
    # the whole robot's CoG in the root frame differs from the description's by millimetres
    c_i = sim_i.backend.d.subtree_com[sim_i.backend.root_body] - sim_i.backend.d.xpos[sim_i.backend.root_body]
    c_r = sim_r.backend.d.subtree_com[sim_r.backend.root_body] - sim_r.backend.d.xpos[sim_r.backend.root_body]
    assert 1e-4 < np.linalg.norm(c_r - c_i) < 0.02


def test_fan_spread_statistics_over_seeds():
    k = np.concatenate([draw_robot(REAL, DESC, np.random.default_rng(s)).thrust_factor for s in range(400)])
    sigma = REAL["rotor"]["thrust_coeff_sigma"]
    n = len(k)
    assert abs(k.mean() - 1.0) < 4 * sigma / math.sqrt(n)
    assert k.std(ddof=1) == pytest.approx(sigma, rel=4 / math.sqrt(2 * n) + 0.02)
    d = draw_robot(REAL, DESC, np.random.default_rng(0)).drag_ratio
    assert np.all(np.sign(d) == np.tile([1.0, -1.0], DESC.n_links))  # counter-rotating pairs


def test_realistic_world_is_deterministic_per_seed():
    a = frames_digest(Simulator(DESC, "empty", SimConfig(profile=REAL, wind=WindConfig(2.0, 30.0, "light")), seed=7))
    b = frames_digest(Simulator(DESC, "empty", SimConfig(profile=REAL, wind=WindConfig(2.0, 30.0, "light")), seed=7))
    c = frames_digest(Simulator(DESC, "empty", SimConfig(profile=REAL, wind=WindConfig(2.0, 30.0, "light")), seed=8))
    assert a == b != c


def test_world_summary_reports_profile_and_draws():
    sim = Simulator(DESC, "empty", SimConfig(profile=REAL), seed=2)
    s = json.loads(json.dumps(sim.world_summary()))
    assert s["profile"] == "realistic" and s["seed"] == 2 and s["wind"] is None
    assert set(s["draws"]["body_errors"]) == set(body_names(DESC))
    assert len(s["draws"]["fan_thrust_factor"]) == sim.n_fans
    assert Simulator(DESC, "empty", SimConfig(), seed=2).world_summary() == {"profile": "ideal", "seed": 2,
                                                                             "physics": "mujoco", "wind": None}


# ------------------------------------------------------------------------------------------------ ESC
def test_esc_curve_matches_the_bench_tables_at_their_voltages_and_interpolates_between():
    esc = DESC.esc
    curve = EscCurve(EscThrustMap(esc), np.ones(3))
    duties = [0.6, 0.7, 0.8]
    for ref in esc.references:  # at a reference voltage the flight stack's fit is exact
        assert np.allclose(curve.thrust(duties, ref.voltage), duty_to_thrust(duties, ref.voltage, esc))
    v0, v1 = 23.2, 24.2
    v = 23.9
    w = (v - v0) / (v1 - v0)
    expect = (1 - w) * duty_to_thrust(duties, v0, esc) + w * duty_to_thrust(duties, v1, esc)
    assert np.allclose(curve.thrust(duties, v), expect)
    # ... which is not what the firmware's calibration (nearest table, (V_ref/V)^1.5) assumes; the flight stack's
    # blend of the two tables' duties (ESC_V_BLEND 1) comes within 0.1 %
    target = np.array([8.0, 8.0, 8.0])
    real = curve.thrust(thrust_to_duty(target, v, esc, voltage_blend=False).tolist(), v)
    assert np.all(np.abs(real - target) > 0.01)
    real = curve.thrust(thrust_to_duty(target, v, esc).tolist(), v)
    assert np.all(np.abs(real - target) < 0.001 * target)
    spread = EscCurve(EscThrustMap(esc), np.array([0.97, 1.0, 1.03]))
    assert np.allclose(spread.thrust(duties, v), expect * [0.97, 1.0, 1.03])
    nominal = EscCurve(EscThrustMap(esc), np.array([0.97, 1.0, 1.03]), interpolate=False)  # esc_curve: 0
    assert np.allclose(nominal.thrust(duties, v), duty_to_thrust(duties, v, esc) * [0.97, 1.0, 1.03])


# ------------------------------------------------------------------------------------------------ IMU
def _imu(**over):
    spec = dict(REAL["imu"], **over)
    return BoardImu(spec, np.random.default_rng(1), np.zeros(3), np.zeros(3), 2, 7.6, 16.4, 638.0), spec


def test_imu_white_noise_over_the_filter_bandwidth():
    imu, spec = _imu(gyro_random_walk=0.0, accel_random_walk=0.0)
    samples = [imu.sample(0.0, (0, 0, 0), (0, 0, 0), (0.0, 0.0), 1.0) for _ in range(4000)]
    x = np.array([s.gyro + s.accel for s in samples])
    sg = spec["gyro_noise_density"] * math.sqrt(math.pi / 2 * spec["gyro_lpf_hz"])
    sa = spec["accel_noise_density"] * math.sqrt(math.pi / 2 * spec["accel_lpf_hz"])
    assert np.allclose(x[:, :3].std(axis=0), sg, rtol=0.06)
    assert np.allclose(x[:, 3:].std(axis=0), sa, rtol=0.06)


def test_imu_bias_random_walk_increments():
    """The bias is a random walk: independent increments of variance rw^2 dt per sample, so its variance grows
    linearly in time (rw in rad/s^2/sqrt(Hz) and m/s^3/sqrt(Hz))."""
    imu, spec = _imu()
    b = []
    for _ in range(5000):
        imu.sample(0.0, (0, 0, 0), (0, 0, 0), (0.0, 0.0), 1.0)
        b.append(imu.bias.copy())
    inc = np.diff(np.array(b), axis=0)
    dt = 1 / spec["rate_hz"]
    assert np.allclose(inc[:, :3].std(axis=0), spec["gyro_random_walk"] * math.sqrt(dt), rtol=0.05)
    assert np.allclose(inc[:, 3:].std(axis=0), spec["accel_random_walk"] * math.sqrt(dt), rtol=0.05)
    assert np.all(np.abs(np.corrcoef(inc[1:, 0], inc[:-1, 0])[0, 1]) < 0.06)


def test_imu_low_pass_is_first_order_at_its_bandwidth():
    imu, spec = _imu()
    imu.sample(0.0, (0, 0, 0), (0, 0, 0), (0.0, 0.0), 0.0)
    s = imu.sample(0.0, (1.0, 0, 0), (2.0, 0, 0), (0.0, 0.0), 0.0)  # a step, seen through one sample
    dt = 1 / spec["rate_hz"]
    assert s.gyro[0] == pytest.approx(1 - math.exp(-2 * math.pi * spec["gyro_lpf_hz"] * dt))
    assert s.accel[0] == pytest.approx(2 * (1 - math.exp(-2 * math.pi * spec["accel_lpf_hz"] * dt)))


def test_imu_vibration_at_the_rotor_frequency():
    imu, spec = _imu()
    f = imu.rotor_hz([16.4, 4.1])
    assert f == pytest.approx([638.0, 319.0])  # speed ~ sqrt(thrust)
    acc = np.array([imu.vibration([16.4, 0.0])[0] for _ in range(2000)])
    w = 2 * math.pi * 638.0
    amp = spec["rotor_mass_kg"] * spec["balance_grade_mm_s"] * 1e-3 * w / 7.6 \
        / math.sqrt(1 + (638.0 / spec["accel_lpf_hz"]) ** 2)
    # a sinusoid along one direction: its peak magnitude is the amplitude (aliased samples still reach it)
    assert np.max(np.linalg.norm(acc, axis=1)) == pytest.approx(amp, rel=0.02)


# ------------------------------------------------------------------------------------------------ mocap
def test_mocap_latency_distribution_and_dropouts():
    cfg = SensorConfig(mocap_latency=REAL["mocap"]["latency_s"], mocap_dropout_prob=REAL["mocap"]["dropout_prob"])
    m = MocapModel(cfg, np.random.default_rng(3), jitter_mean=REAL["mocap"]["jitter_mean_s"], stamp_on_arrival=True)
    n = 20000
    for k in range(n):
        m.sample(0.01 * k, ((0.0, 0.0, 1.0), (1.0, 0.0, 0.0, 0.0)), (), 1.0)
    extra = np.array(m.latencies) - REAL["mocap"]["latency_s"]
    assert stats.kstest(extra, "expon", args=(0, REAL["mocap"]["jitter_mean_s"])).pvalue > 0.01
    p = REAL["mocap"]["dropout_prob"]
    assert abs(m.dropped / n - p) < 4 * math.sqrt(p * (1 - p) / n)
    out = m.deliver(1e9)
    deliver = [d for d, _, _ in out]
    assert deliver == sorted(deliver)
    assert all(s.time_s == pytest.approx(d) for d, s, _ in out)  # stamped on arrival


def test_mocap_latency_record_is_bounded():
    """The realised-latency record keeps the latest LATENCY_WINDOW samples, not one entry per sample of the
    flight (a long flight leaked memory): after three windows of samples it holds one window, the newest."""
    cfg = SensorConfig(mocap_latency=0.004)
    m = MocapModel(cfg, np.random.default_rng(4), jitter_mean=0.002)
    n = 3 * MocapModel.LATENCY_WINDOW
    deliver = []
    for k in range(n):
        m.sample(0.01 * k, ((0.0, 0.0, 1.0), (1.0, 0.0, 0.0, 0.0)), (), 1.0)
        deliver.append(m.pending[-1][0] - 0.01 * k)
        m.deliver(0.01 * k)                     # delivered as the frames go (the queue stays short too)
    assert len(m.latencies) == MocapModel.LATENCY_WINDOW
    assert list(m.latencies) == deliver[-MocapModel.LATENCY_WINDOW:]
    assert len(m.pending) <= 2


# ------------------------------------------------------------------------------------------------ servos
def test_servo_gains_from_the_datasheet_closed_form():
    pwm = REAL["servo_common"]["pwm_limit"]
    spec = REAL["joint_servo"]
    s = servo_physics(spec, pwm)
    n = spec["gear_ratio"]
    k_servo = spec["stall_torque_nm"] * spec["position_p_gain"] / 128 / pwm / (2 * math.pi / 4096)
    assert s.kp == pytest.approx(n * n * k_servo)
    assert s.kv == pytest.approx(n * n * spec["stall_torque_nm"] / spec["no_load_speed"])
    assert s.max_torque == pytest.approx(n * spec["stall_torque_nm"]) and s.max_speed == pytest.approx(
        spec["no_load_speed"] / n)


def test_servo_readout_quantises_position_and_velocity_from_the_encoder():
    scale = np.array([0.001534])
    servo = servo_physics(REAL["gimbal_servo"], REAL["servo_common"]["pwm_limit"])
    r = ServoReadout([servo], scale)
    true_v = 0.37  # rad/s
    reported = []
    for k in range(0, 41):
        t = 0.005 * k
        r.capture(t, np.array([true_v * t]), np.zeros(1))
        if k % 2 == 0 and k > 0:
            angles, _, v = r.read(t)
            assert angles[0] == pytest.approx(true_v * (t - 0.005))  # the read latency
            reported.append(v[0])
    rep = np.array(reported[1:])
    lsb = servo.velocity_lsb
    assert np.allclose(rep / lsb, np.rint(rep / lsb))  # whole velocity units
    assert not np.allclose(rep, true_v)  # from encoder counts, not the true velocity ...
    assert rep.mean() == pytest.approx(true_v, abs=scale[0] / 0.01 / len(rep) + lsb)  # ... but unbiased


def test_realistic_servo_velocity_is_what_the_servo_reports():
    sim = Simulator(DESC, "empty", SimConfig(profile=REAL, initial_position=(0, 0, 1.0)), seed=1)
    q0 = sim.backend.servo_angles()
    duty = thrust_to_duty(np.full(sim.n_fans, 9.0), 22.8, DESC.esc)
    prev = None
    for k in range(30):
        f = sim.step(sim.command_from_physical(duty, q0 + np.r_[np.zeros(DESC.n_joints), np.full(8, 0.002 * k)]))
        counts = np.asarray(f.servo.position, float)
        if prev is not None:
            fd = (counts - prev) * sim.scales.scale / sim.period
            lsb = np.array([m.velocity_lsb for m in sim.servo_models])
            assert np.allclose(f.servo.velocity, np.rint(fd / lsb) * lsb)
        prev = counts
    true_v = sim.backend.servo_velocities()
    assert not np.allclose(f.servo.velocity, true_v)


ROBOTS = Path(__file__).parents[1] / "params" / "robots"


@pytest.mark.parametrize("name", [None] + sorted(p.name for p in ROBOTS.glob("*.yaml")))
def test_identified_gimbal_gains_are_the_descriptions(name):
    """Every robot description in the repository carries its gimbal servo's identified eqs 13-14 gains (the ideal
    world simulates them and `dragon analyze stability` reads them): the six- and three-link descriptions kept
    the invented 225 / 21 (w_n 15 rad/s against the identified 40), whose lag alone made the six-link zig-zag's
    long axis (0.093 kg m^2) oscillate and diverge after a 0.09 Nms kick (docs/six_link.md sec. 6)."""
    desc = load_description(ROBOTS / name) if name else DESC
    got = identify_gimbal_gains(desc, REAL)
    g = desc.gimbal_servo
    for name in ("kp_roll", "kd_roll", "kp_pitch", "kd_pitch"):
        assert getattr(g, name) == pytest.approx(got[name], rel=1e-3), name
    assert got["roll_fit_rms"] < 2e-3 and got["pitch_fit_rms"] < 2e-3


def test_step_fit_recovers_a_known_second_order_system():
    t = np.linspace(0, 0.5, 2001)
    for wn, zeta in ((30.0, 0.4), (50.0, 1.0), (80.0, 2.0)):
        assert fit_second_order(t, second_order_step(t, wn, zeta)) == pytest.approx((wn, zeta), rel=1e-4)


def test_linear_servo_identifies_to_its_stiffness_over_inertia():
    servo = servo_physics(REAL["gimbal_servo"], REAL["servo_common"]["pwm_limit"])
    inertia = 0.0086
    t, y = simulate_step(servo, inertia)
    wn, zeta = fit_second_order(t, y / 0.05)
    assert wn * wn == pytest.approx(servo.kp / inertia, rel=0.01)
    assert 2 * zeta * wn == pytest.approx(servo.kv / inertia, rel=0.01)


# ------------------------------------------------------------------------------------------------ wind
def test_dryden_scales_follow_mil_f_8785c():
    sigma, length = dryden_scales(1.0, "moderate")  # below 10 ft: the 10 ft values
    h = 10.0
    assert length[2] == pytest.approx(h * 0.3048)
    assert length[0] == pytest.approx(h / (0.177 + 0.000823 * h) ** 1.2 * 0.3048)
    assert sigma[2] == pytest.approx(0.1 * 30 * 0.514444)
    assert sigma[0] == pytest.approx(sigma[2] / (0.177 + 0.000823 * h) ** 0.4)


def test_dryden_variance_and_spectrum():
    T, V = 0.01, 15.0  # longest correlation time L_u / V = 1.5 s: 1300 of them in the record
    turb = DrydenTurbulence("light", 1.0, V, T, np.random.default_rng(5))
    x = np.array([turb.step() for _ in range(200000)])
    assert np.allclose(x.var(axis=0), turb.sigma ** 2, rtol=0.12)
    f, pxx = signal.welch(x, fs=1 / T, axis=0, nperseg=4096)
    band = (f > 0.05) & (f < 3.0)
    for k in range(3):
        # Welch's one-sided PSD per Hz = Phi(omega) per rad/s x 2 pi
        expect = 2 * math.pi * dryden_psd(2 * math.pi * f[band], turb.sigma[k], turb.length[k], V, k == 0)
        ratio = pxx[band, k] / expect
        assert np.median(ratio) == pytest.approx(1.0, abs=0.12), k


def test_wind_drag_closed_form_and_in_the_simulator():
    area = link_drag_areas(DESC, 0.06)
    w = WindModel(WindConfig(5.0, 90.0), area, 0.01, np.random.default_rng(0))
    assert np.allclose(w.advance(), [5.0, 0.0, 0.0], atol=1e-12)  # 90 deg: towards the east (+x)
    v = np.zeros((DESC.n_links, 3))
    v[1] = [1.0, 0.0, 0.0]
    f = w.drag(v)
    assert f[0] == pytest.approx([0.5 * AIR_DENSITY * area[0] * 25.0, 0, 0])
    assert f[1] == pytest.approx([0.5 * AIR_DENSITY * area[1] * 16.0, 0, 0])
    sim = Simulator(DESC, "empty", SimConfig(initial_position=(0, 0, 2.0), wind=WindConfig(5.0, 90.0),
                                             noise_scale=0.0, thrust_noise=0.0), seed=0)
    x0 = sim.last_frame.truth.cog_position[1]  # NED east
    for _ in range(20):
        sim.step(None)
    links = sim.backend.link_bodies()
    assert np.all(sim.backend.d.xfrc_applied[links, 0] > 0)
    assert sim.last_frame.truth.cog_position[1] > x0  # blown east while falling
    assert parse_wind("3") == (3.0, 0.0) and parse_wind("3:45") == (3.0, 45.0)


def test_servo_single_delay_fast_path_gives_the_general_rows():
    """ServoTrajectory's two-slew path (one delay for all servos, one target landing mid-period: the realistic
    profile's bus latency) against its general segmented path, bit for bit."""
    from sim_bridge.servos import ServoTrajectory
    rng = np.random.default_rng(0)
    for trial in range(60):
        n_sub, dt = int(rng.choice([5, 10, 20])), 0.001
        delay = float(rng.choice([0.0, 0.003, 0.005, 0.0105, 0.02]))
        fast, general = (ServoTrajectory(np.full(4, delay), np.full(4, 2.0), dt, n_sub) for _ in range(2))
        general._one_change = lambda *a: False
        for k in range(20):
            t0 = k * n_sub * dt
            target = rng.normal(size=4) if rng.random() < 0.7 else fast.targets[-1].copy()
            rows = []
            for st in (fast, general):
                out = np.empty((n_sub, 4))
                st.receive(t0, target.copy())
                st.setpoints(t0, None, None, out)
                rows.append(out)
            assert np.array_equal(rows[0], rows[1]), (trial, k)


def test_dragon_sim_json_summary_reports_the_world(capsys):
    argv = ["sim", "--realtime", "--speed", "20", "--duration", "0.05", "--json", "--port", "0", "--control-port",
            "0", "--seed", "3", "--wind", "2:90", "--turbulence", "light"]
    assert dragon(argv) == 0
    w = json.loads(capsys.readouterr().out)["world"]
    assert w["profile"] == "realistic" and w["profile_origin"] == "realistic" and w["seed"] == 3
    assert w["wind"] == {"speed_m_s": 2.0, "direction_deg": 90.0, "turbulence": "light", "turbulence_model": "dryden"}
    assert w["physics"] == "mujoco" and w["wind_seen"]["frames"] == 5  # 0.05 s at 100 Hz
    expect = Simulator(DESC, "empty", SimConfig(profile=REAL), seed=3).draws.summary()
    assert w["draws"] == json.loads(json.dumps(expect))
    assert dragon(argv[:-4] + ["--profile", "ideal"]) == 0
    assert json.loads(capsys.readouterr().out)["world"] == {"profile": "ideal", "seed": 3, "physics": "mujoco",
                                                            "wind": None}


def test_dragon_sitl_rejects_a_bad_profile_before_starting_anything(capsys):
    assert dragon(["sitl", "--scenario", "hover", "--profile", "nope"]) == 2
    assert "unknown profile 'nope'" in capsys.readouterr().err
