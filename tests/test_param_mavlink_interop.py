"""Interop with MAVProxy 1.8.75 (headless, driven through stdin; reference mavlink.md 5.1): a .parm that MAVProxy
saved from our vehicle loads with `dragon param load`, and one that `dragon param save` wrote loads with MAVProxy's
`param load`. Both tools talk to the same vehicle (the in-test harness: the real GcsLink and ParameterRegistry)."""
import numpy as np
import pytest

from flightstack.parameters import read_param_file

from .test_gcs_support import link_of, run_cli, serviced_vehicle
from .test_link_mavproxy import MavProxy, wait_until

pytestmark = pytest.mark.interop

A = {"POS_KP_X": 4.1, "ATT_KD_Y": 0.3, "FS_MOCAP_TMO": 0.25, "ALLOC_ITER_MAX": 7}
C = {"POS_KP_Y": 2.25, "ATT_KP_P": 12.5, "LAND_SPEED": 0.35, "ALLOC_SR_ITER": 4}


def same(values: dict, registry) -> bool:
    return all(np.float32(registry.get(n)) == np.float32(v) for n, v in values.items())


def mavproxy_shows(mavproxy: MavProxy, name: str, value: float, attempts: int = 20) -> bool:
    """Ask MAVProxy (`param show NAME`) until it reports `value` for NAME (bounded)."""
    for _ in range(attempts):
        mavproxy.send(f"param show {name}")
        line = mavproxy.expect(name, timeout=5)
        shown = line.split(name, 1)[1].split()
        if shown and np.float32(float(shown[0])) == np.float32(value):
            return True
        wait_until(lambda: False, timeout=0.1)
    return False


def test_parameter_files_travel_between_mavproxy_and_dragon_param(tmp_path):
    with serviced_vehicle() as vehicle:
        reg = vehicle.registry
        assert all(n in reg for n in (*A, *C))
        reg.set_many(A)
        mavproxy = MavProxy(f"udpout:127.0.0.1:{vehicle.port}", tmp_path)
        try:
            mavproxy.expect("Detected vehicle 1:1")
            mavproxy.expect(f"Received {len(reg)} parameters")
            # MAVProxy -> dragon param load
            mavproxy.send("param save mavproxy.parm")
            mavproxy.expect(f"Saved {len(reg)} parameters to mavproxy.parm")
            saved_by_mavproxy = tmp_path / "mavproxy.parm"
            assert sorted(read_param_file(saved_by_mavproxy)) == sorted(reg.names())
            reg.reset()
            assert not same(A, reg)
            rc, out, err = run_cli("param", "load", saved_by_mavproxy, "--link", link_of(vehicle))
            assert rc == 0, out + err
            assert f"{len(A)} applied, {len(reg) - len(A)} unchanged, 0 rejected, 0 unknown" in out
            assert same(A, reg)

            # dragon param save -> MAVProxy param load
            reg.set_many(C)
            ours = tmp_path / "dragon.parm"
            assert run_cli("param", "save", ours, "--link", link_of(vehicle))[0] == 0
            reg.reset(list(C))
            # MAVProxy's load skips values equal to what it last heard: wait until it has heard the reset
            for name in C:
                assert mavproxy_shows(mavproxy, name, reg.get(name)), mavproxy.transcript[-10:]
            mavproxy.send(f"param load {ours}")
            line = mavproxy.expect(f"Loaded {len(reg)} parameters from {ours}")
            assert wait_until(lambda: same(C, reg), timeout=10), \
                {n: reg.get(n) for n in C} | {"mavproxy": line, "transcript": mavproxy.transcript[-20:]}
            assert f"(changed {len(C)})" in line          # MAVProxy sent exactly the values that differ
        finally:
            mavproxy.stop()
