"""`dragon gcs sim-event`: a fault sent live to a running bridge's control port (tools/gcs/sim_event_cli.py), as a
user flying SITL by hand would: accepted and applied, refused with the bridge's whole reason, refused before
sending when it cannot be sent live, and no answer when no bridge listens."""
import json
import threading
import time

from sim_bridge.server import BridgeServer
from sim_bridge.simulator import SimConfig, Simulator
from tools.sitl.hil import free_udp_port

from .test_gcs_support import run_cli


def _bridge(duration=1.5):
    control = free_udp_port()
    sim = Simulator(config=SimConfig(thrust_noise=0.0, noise_scale=0.0))
    server = BridgeServer(sim, port=0, lockstep=False, control_port=control, duration=duration, log=lambda m: None)
    server.bind()
    result = {}
    thread = threading.Thread(target=lambda: result.update(server.serve()), daemon=True)
    thread.start()
    return sim, control, thread, result


def test_a_live_fault_is_applied_and_a_bad_one_refused_with_its_reason():
    sim, control, thread, result = _bridge()
    rc, out, err = run_cli("gcs", "sim-event", "rotor_loss", "1", "0.5", "--control-port", control, "--json")
    assert rc == 0, err
    assert json.loads(out) == {"event": "rotor_loss", "args": [1.0, 0.5], "at": None, "result": "ACCEPTED",
                               "text": None}
    rc, out, err = run_cli("gcs", "sim-event", "battery_soc", "1.5", "--control-port", control)
    assert rc == 1 and out == ""
    assert err.strip().endswith("now: sim event: event 'battery_soc': soc must be in [0, 1], got 1.5)")       # the bridge's reason, whole
    # a time already gone by: the real-time bridge's clock is past 0.05 s first (a busy machine starves its thread;
    # three in-process commands took less than 50 ms of simulated time there)
    deadline = time.monotonic() + 5.0
    while sim.time <= 0.1 and time.monotonic() < deadline:
        time.sleep(0.01)
    assert sim.time > 0.1
    rc, out, err = run_cli("gcs", "sim-event", "mocap_dropout", "0.2", "--at", "0.05", "--control-port", control)
    assert rc == 1 and "is past" in err
    thread.join(10)
    assert [(e["name"], e["args"]) for e in result["events"]] == [("rotor_loss", [1.0, 0.5])]
    assert sim.fan_scale.min() < 1.0


def test_what_cannot_be_sent_is_refused_before_sending_and_no_bridge_is_no_answer():
    for argv, needle in ((["bogus"], "unknown event 'bogus'; live events: battery_soc"),
                         (["release_on_grip", "3"], "dragon sim --event T:release_on_grip:FORCE"),
                         (["rotor_loss", "1"], "takes ROTOR FRACTION (2 required), got 1"),
                         (["battery_soc", "nan"], "finite numbers"),
                         (["battery_soc", "0.5", "--at", "-1"], "--at -1.0")):
        rc, out, err = run_cli("gcs", "sim-event", *argv)
        assert rc == 2 and needle in err, (argv, err)
    rc, out, err = run_cli("gcs", "sim-event", "battery_soc", "0.5", "--control-port", free_udp_port(),
                           "--timeout", "0.3")
    assert rc == 3 and "NO_ANSWER" in err and "is a bridge running" in err
