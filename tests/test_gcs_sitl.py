"""The ground tools against a lockstep SITL vehicle: `dragon sim --lockstep` + `dragon fly` as separate processes
on free loopback ports, the tools on the GCS link exactly as an operator runs them. The monitor reflects the real
mode and a parameter change; every gcs command flies the vehicle (and a refused one exits 1); `param save` then
`param load` round-trips all values; a load with an unknown and an out-of-range entry reports both and is refused
whole: the vehicle keeps every old value."""
import pytest

from .test_gcs_support import SitlVehicle, run_cli, run_json

pytestmark = pytest.mark.sitl


@pytest.fixture(scope="module")
def sitl(tmp_path_factory):
    vehicle = SitlVehicle(tmp_path_factory.mktemp("sitl_vehicle"))
    try:
        yield vehicle
    finally:
        vehicle.close()


def snapshot(sitl, *extra):
    rc, snap, err = run_json("gcs", "monitor", "--once", "--json", "--link", sitl.link, *extra)
    assert rc == 0 and snap["complete"], err + sitl.logs()
    return snap


def test_monitor_reflects_the_mode_and_a_parameter_change(sitl):
    snap = snapshot(sitl, "--param", "POS_KP_Z")
    assert (snap["mode"], snap["armed"], snap["landed_state"]) == ("DISARMED", False, "ON_GROUND")
    assert snap["prearm"]["ok"] is True and snap["health"]["sensors"]["mocap"] == "ok"
    assert abs(snap["cog"]["position"][2]) < 0.2 and len(snap["rotors"]["thrust"]) == 4
    assert len(snap["joints"]["q"]) == 6 and snap["joints"]["pose"] == "normal"
    assert snap["loop"]["rate_hz"] == 100 and snap["link"]["lost"] == 0
    assert snap["params"] == {"POS_KP_Z": 2.8}
    assert run_cli("param", "set", "POS_KP_Z", "3.1", "--link", sitl.link)[0] == 0
    snap = snapshot(sitl, "--param", "POS_KP_Z")
    assert snap["params"] == {"POS_KP_Z": 3.1}
    assert run_cli("param", "set", "POS_KP_Z", "2.8", "--link", sitl.link)[0] == 0


def test_every_command_flies_the_vehicle(sitl):
    link = sitl.link
    rc, _, err = run_cli("gcs", "takeoff", "1", "--link", link)
    assert rc == 1 and "DENIED (Takeoff: not armed)" in err
    assert snapshot(sitl)["mode"] == "DISARMED"                          # the refusal changed nothing
    rc, out, err = run_cli("gcs", "arm", "--wait", "--link", link)
    assert rc == 0 and "arm: ACCEPTED" in out, err
    assert snapshot(sitl)["mode"] == "IDLE"
    rc, out, err = run_cli("gcs", "takeoff", "1.0", "--wait", "--link", link)
    assert rc == 0 and "takeoff: done" in out, err + sitl.logs()
    snap = snapshot(sitl)
    home_z = snap["cog"]["target"][2] - 1.0
    assert snap["mode"] == "HOVER" and snap["landed_state"] == "IN_AIR"
    x, y, z = snap["cog"]["position"]
    rc, out, err = run_cli("gcs", "hold", f"{x + 0.3:.3f}", f"{y:.3f}", f"{z + 0.2:.3f}", "20", "--wait",
                           "--tolerance", "0.05", "--link", link)
    assert rc == 0 and "hold: done" in out, err
    snap = snapshot(sitl)
    assert snap["cog"]["target"] == pytest.approx([x + 0.3, y, z + 0.2], abs=2e-3)
    assert snap["attitude"]["yaw_target"] == pytest.approx(0.349066, abs=1e-4)   # 20 deg, ENU
    rc, out, err = run_cli("gcs", "transform", "transformed", "--wait", "--link", link)
    assert rc == 0 and "transform: done" in out, err + sitl.logs()
    snap = snapshot(sitl)
    assert snap["mode"] == "HOVER" and snap["joints"]["pose"] == "transformed"
    assert snap["joints"]["q"][0] == pytest.approx(-0.6, abs=0.05)
    rc, out, err = run_cli("gcs", "transform", "normal", "--wait", "--link", link)
    assert rc == 0 and "transform: done" in out, err
    rc, out, err = run_cli("gcs", "disarm", "--link", link)              # flying: refused without --force
    assert rc == 1 and "DENIED (Disarm: flying (HOVER)" in err
    rc, out, err = run_cli("gcs", "land", "--wait", "--wait-timeout", "90", "--link", link)
    assert rc == 0 and "land: done" in out, err + sitl.logs()
    snap = snapshot(sitl)
    assert (snap["mode"], snap["armed"]) == ("DISARMED", False)
    assert snap["cog"]["position"][2] == pytest.approx(home_z, abs=0.1)
    rc, _, err = run_cli("gcs", "disarm", "--link", link)
    assert rc == 1 and "Disarm: already disarmed" in err
    assert sitl.alive()


def test_param_save_load_round_trip_and_a_partial_load(sitl, tmp_path):
    link = sitl.link
    rc, before, _ = run_json("param", "fetch", "--json", "--link", link)
    assert rc == 0 and len(before) > 50
    path = tmp_path / "sitl.parm"
    assert run_cli("param", "save", path, "--link", link)[0] == 0
    for name, value in (("ATT_KP_R", "14"), ("POS_KD_Z", "3.3"), ("ALLOC_TOL", "2e-06")):
        assert run_cli("param", "set", name, value, "--link", link)[0] == 0
    rc, out, _ = run_cli("param", "load", path, "--link", link)
    assert rc == 0 and f"3 applied, {len(before) - 3} unchanged, 0 rejected, 0 unknown" in out
    rc, after, _ = run_json("param", "fetch", "--json", "--link", link)
    assert after == before
    qgc = tmp_path / "sitl.params"
    assert run_cli("param", "save", qgc, "--link", link)[0] == 0
    assert run_cli("param", "diff", qgc, "--link", link)[0] == 0

    mixed = tmp_path / "mixed.parm"
    mixed.write_text("ATT_KP_P 14.5\nATT_KP_PP 1\nPOS_KP_Y 99\nPOS_KD_X 4.4\n")
    rc, rep, _ = run_json("param", "load", mixed, "--json", "--link", link)
    assert rc == 1 and rep["sent"] is False                 # all or nothing: refused whole
    assert rep["applied"] == {}
    assert rep["unknown"] == {"ATT_KP_PP": 1.0}
    assert rep["rejected"]["POS_KP_Y"]["error"] == "VALUE_OUT_OF_RANGE"
    assert "out of range" in rep["rejected"]["POS_KP_Y"]["reason"]
    rc, now, _ = run_json("param", "fetch", "--json", "--link", link)
    assert now == before and "ATT_KP_PP" not in now
    assert run_cli("param", "load", path, "--link", link)[0] == 0          # back to the saved values
