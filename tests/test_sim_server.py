"""The lockstep MAVLink server against the reference client, live events, bad input, and `dragon sim`."""
import json
import os
import socket
import subprocess
import sys
import threading

import numpy as np
import pytest

from params.mavlink import dragon as mavlink
from sim_bridge.link_types import ActuatorCommand
from sim_bridge.reference_client import ReferenceClient
from sim_bridge.server import BridgeServer
from sim_bridge.simulator import SimConfig, Simulator


def _start(scene="empty", **kw):
    sim = Simulator(scene=scene, config=SimConfig(thrust_noise=0.0, noise_scale=0.0))
    server = BridgeServer(sim, port=0, log=lambda m: None, **kw)
    port = server.bind()
    result = {}
    thread = threading.Thread(target=lambda: result.update(server.serve()), daemon=True)
    thread.start()
    return sim, server, ReferenceClient(port), thread, result


def _hold(sim, f, armed=False):
    return ActuatorCommand(f.frame_seq, f.time_usec, armed, np.zeros(8),
                           sim.scales.to_counts(sim.initial_targets))


@pytest.mark.parametrize("spin", [0.0, 0.004])
def test_lockstep_frames_wait_for_commands_and_end_at_the_duration(spin):
    """Blocking, and polling for `spin` s first: answers inside and after the polling window (every 7th frame
    answered 10 ms late) are all taken, in order."""
    import time
    sim, server, client, thread, result = _start(duration=0.5, control_port=None, spin=spin)
    seqs, times = [], []
    while (msgs := client.read_frame()) is not None:
        f = msgs[-1]
        assert f.get_type() == "DRAGON_SIM_FRAME" and f.lockstep == 1
        seqs.append(f.frame_seq)
        times.append(f.time_usec)
        assert sim.frame_seq == f.frame_seq  # the bridge waits for us
        if f.frame_seq % 7 == 3:
            time.sleep(0.01)
        client.send_command(_hold(sim, f))
    thread.join(10)
    assert seqs == list(range(51)) and times == [10000 * k for k in range(51)]
    assert result["reason"] == "duration" and result["commands"] == 50 and result["frames"] == 51


def test_stale_and_bad_commands_and_live_events():
    sim, server, client, thread, result = _start(scene="box", duration=0.3, control_port=None)
    f = client.read_frame()[-1]
    client.send_command(ActuatorCommand(f.frame_seq + 5, 0, False, np.zeros(8), np.zeros(14, dtype=int)))  # stale
    client.send_message(client.mav.command_long_encode(1, 220, mavlink.MAV_CMD_DRAGON_SIM_EVENT, 0,
                                                       mavlink.DRAGON_SIM_EVENT_RELEASE_OBJECT, 0, 0, 0, 0, 0, 0))
    client.send_message(client.mav.command_long_encode(1, 220, mavlink.MAV_CMD_DRAGON_SIM_EVENT, 0,
                                                       mavlink.DRAGON_SIM_EVENT_ROTOR_LOSS, 9, 0.5, 0, 0, 0, 0))
    client.send_message(client.mav.command_long_encode(1, 220, 12345, 0, 0, 0, 0, 0, 0, 0, 0))
    client.send_command(_hold(sim, f))
    acks, texts = [], []
    while (msgs := client.read_frame()) is not None:
        acks += [(m.command, m.result) for m in msgs if m.get_type() == "COMMAND_ACK"]
        texts += [m.text for m in msgs if m.get_type() == "STATUSTEXT"]
        f = msgs[-1]
        if f.frame_seq == 3:  # a malformed command (4 ESCs): rejected, the previous one is held
            client.send_command(ActuatorCommand(f.frame_seq, f.time_usec, True, np.full(4, 0.7), np.zeros(14, int)))
        else:
            client.send_command(_hold(sim, f))
    thread.join(10)
    assert (mavlink.MAV_CMD_DRAGON_SIM_EVENT, mavlink.MAV_RESULT_ACCEPTED) in acks
    assert (mavlink.MAV_CMD_DRAGON_SIM_EVENT, mavlink.MAV_RESULT_DENIED) in acks  # rotor 9 does not exist
    assert (12345, mavlink.MAV_RESULT_UNSUPPORTED) in acks
    assert any("rotor" in t for t in texts) and any("rejected" in t for t in texts)
    assert result["stale_commands"] == 1 and result["rejected_commands"] == 1
    assert [e["name"] for e in result["events"]] == ["release_object"] and not sim.backend.hand_holding()
    assert result["reason"] == "duration"


def test_udp_control_port_events():
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.bind(("127.0.0.1", 0))
        control = probe.getsockname()[1]
    sim, server, client, thread, result = _start(scene="box", duration=0.2, control_port=control)
    udp = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    udp.settimeout(5)
    gcs = mavlink.MAVLink(None, 255, 190)
    f = client.read_frame()[-1]
    udp.sendto(gcs.command_long_encode(1, 220, mavlink.MAV_CMD_DRAGON_SIM_EVENT, 0,
                                       mavlink.DRAGON_SIM_EVENT_RELEASE_OBJECT, 0, 0, 0, 0, 0, 0).pack(gcs),
               ("127.0.0.1", control))
    client.send_command(_hold(sim, f))
    while (msgs := client.read_frame()) is not None:
        client.send_command(_hold(sim, msgs[-1]))
    thread.join(10)
    ack = mavlink.MAVLink(None).parse_buffer(udp.recvfrom(1024)[0])[0]
    udp.close()
    assert ack.get_type() == "COMMAND_ACK" and ack.result == mavlink.MAV_RESULT_ACCEPTED and ack.target_system == 255
    assert [e["name"] for e in result["events"]] == ["release_object"]


def test_udp_events_at_a_simulation_time_and_a_past_one_refused():
    """param4 places the event at that simulation time (the scenario driver's faults); a time already past is
    DENIED with the bridge's reason in a STATUSTEXT, and nothing is queued."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.bind(("127.0.0.1", 0))
        control = probe.getsockname()[1]
    sim, server, client, thread, result = _start(duration=0.5, control_port=control)
    udp = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    udp.settimeout(5)
    gcs = mavlink.MAVLink(None, 255, 190)
    replies = []

    def event(kind, arg, at):
        udp.sendto(gcs.command_long_encode(1, 220, mavlink.MAV_CMD_DRAGON_SIM_EVENT, 0, kind, arg, 0, at, 0, 0, 0)
                   .pack(gcs), ("127.0.0.1", control))

    f = client.read_frame()[-1]
    event(mavlink.DRAGON_SIM_EVENT_MOCAP_DROPOUT, 0.1, 0.3)
    client.send_command(_hold(sim, f))
    while (msgs := client.read_frame()) is not None:
        f = msgs[-1]
        if f.frame_seq == 20:                          # t = 0.2: a time already past
            event(mavlink.DRAGON_SIM_EVENT_NOISE_SCALE, 2.0, 0.1)
        client.send_command(_hold(sim, f))
    thread.join(10)
    parser = mavlink.MAVLink(None)
    while True:
        try:
            replies += parser.parse_buffer(udp.recvfrom(1024)[0]) or []
        except socket.timeout:
            break
        if sum(m.get_type() == "COMMAND_ACK" for m in replies) == 2:
            break
    udp.close()
    acks = [m.result for m in replies if m.get_type() == "COMMAND_ACK"]
    assert acks == [mavlink.MAV_RESULT_ACCEPTED, mavlink.MAV_RESULT_DENIED]
    assert [m.text for m in replies if m.get_type() == "STATUSTEXT"] == ["sim event: noise_scale: t=0.1 s is past (now 0.20)"]
    assert [(e["name"], e["time"]) for e in result["events"]] == [("mocap_dropout", pytest.approx(0.3))]
    assert sim.noise_scale == 0.0


def test_client_disconnect_ends_a_lockstep_run():
    sim, server, client, thread, result = _start(control_port=None)
    for _ in range(3):
        client.send_command(_hold(sim, client.read_frame()[-1]))
    client.close()
    thread.join(10)
    assert result["reason"] == "client disconnected" and result["frames"] >= 3


def test_free_running_mode_paces_and_uses_the_latest_command():
    sim, server, client, thread, result = _start(lockstep=False, speed=20.0, duration=1.0, control_port=None)
    n = 0
    while (msgs := client.read_frame()) is not None:
        f = msgs[-1]
        assert f.lockstep == 0
        if n == 0:
            client.send_command(_hold(sim, f, armed=True))
        n += 1
    thread.join(10)
    assert result["reason"] == "duration" and result["frames"] == 101 and result["commands"] >= 1
    assert 0.03 < result["wall_time_s"] < 5.0  # paced: 1 s at 20x is 0.05 s


def test_dragon_sim_cli_lockstep_end_to_end(tmp_path):
    proc = subprocess.Popen([sys.executable, "-m", "tools.cli", "sim", "--scene", "plate", "--lockstep", "--port", "0",
                             "--control-port", "0", "--duration", "0.2", "--json", "--event", "0.1:push_plate",
                             "--seed", "4", "--profile", "ideal"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            cwd=os.path.dirname(os.path.dirname(__file__)))
    line = proc.stderr.readline()
    assert "listening on 127.0.0.1:" in line, line
    port = int(line.split("127.0.0.1:")[1].split()[0])
    client = ReferenceClient(port)
    types = set()
    while (msgs := client.read_frame()) is not None:
        types |= {m.get_type() for m in msgs}
        f = msgs[-1]
        client.send_command(ActuatorCommand(f.frame_seq, f.time_usec, False, np.zeros(8), np.zeros(14, dtype=int),
                                            0))
    out, err = proc.communicate(timeout=30)
    assert proc.returncode == 0, err
    summary = json.loads(out)
    assert summary["frames"] == 21 and summary["scene"] == "plate" and summary["events"][0]["name"] == "push_plate"
    assert {"HIGHRES_IMU", "ODOMETRY", "DRAGON_SERVO_STATE", "BATTERY_STATUS", "DRAGON_OBJECT_POSE",
            "DRAGON_GROUND_TRUTH", "DRAGON_SIM_FRAME"} <= types


@pytest.mark.parametrize("argv, message", [
    (["--scene", "moon"], "unknown scene"),
    (["--event", "1:release_object"], "held object"),
    (["--initial-pose", "pretzel"], "unknown pose"),
    (["--rotor-loss", "two"], "I:FRACTION"),
    (["--rate-hz", "300"], "integer multiple"),
])
def test_dragon_sim_rejects_bad_options(argv, message, capsys):
    from tools.cli import main
    assert main(["sim", *argv, "--port", "0", "--control-port", "0", "--duration", "0.1"]) == 2
    assert message in capsys.readouterr().err


def test_lockstep_wall_time_runs_from_the_first_frame_not_the_wait_for_a_client():
    import time
    sim = Simulator(scene="empty", config=SimConfig(thrust_noise=0.0, noise_scale=0.0))
    server = BridgeServer(sim, port=0, log=lambda m: None, duration=0.2, control_port=None)
    port = server.bind()
    result = {}
    thread = threading.Thread(target=lambda: result.update(server.serve()), daemon=True)
    thread.start()
    time.sleep(0.6)                                  # the flight stack takes its time to start
    client = ReferenceClient(port)
    while (msgs := client.read_frame()) is not None:
        client.send_command(_hold(sim, msgs[-1]))
    thread.join(10)
    assert result["frames"] == 21 and result["wall_time_s"] < 0.5   # 20 frames of work, not the 0.6 s wait
