"""Bad input to the `dragon` commands is refused with one message naming the option or file and what is allowed,
before any process starts or anything changes (issue 15, item 4). Every case runs the real CLI in this process."""
import copy

import pytest
import yaml

from flightstack.parameters import ParameterError, ParameterRegistry
from params.robot_description import chain_description, description_to_dict, raw_description

from .test_gcs_support import run_cli


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("bad")
    raw = raw_description()
    for pose in ("normal", "transformed"):
        e = copy.deepcopy(raw)
        e["poses"].pop(pose)
        (d / f"no_{pose}.yaml").write_text(yaml.safe_dump(e))
    (d / "eight.yaml").write_text(yaml.safe_dump(description_to_dict(chain_description(8))))
    (d / "binary.dat").write_bytes(bytes(range(256)) * 4)
    (d / "empty.parm").write_text("")
    (d / "comments.parm").write_text("# only a comment\n\n")
    (d / "huge.parm").write_text("# padding\n" * 120_000)
    (d / "one_unknown.parm").write_text("POS_KP_X 4.5\nPOS_KP_Q 1.0\n")
    return d


def refused(argv, *needles):
    rc, out, err = run_cli(*argv)
    assert rc == 2, (argv, rc, out[-500:], err[-500:])
    text = err.strip()
    # one message (a file with several problems lists them under it, one per line)
    assert "Traceback" not in text and text.startswith("dragon: ") and text.count("dragon: ") == 1, text
    for needle in needles:
        assert needle in text, (needle, text)
    return text


def test_sitl_refuses_a_bogus_gcs_url_at_once():
    refused(["sitl", "--scenario", "hover", "--gcs", "bogus"], "--gcs: link URL 'bogus'", "udpin, udpout, tcp, tcpin")
    refused(["sitl", "--scenario", "hover", "--gcs", "udpout:127.0.0.1:99999"], "--gcs", "out of range")


def test_a_control_port_the_bridge_cannot_bind_is_refused():
    import socket
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as taken:
        taken.bind(("127.0.0.1", 0))
        port = taken.getsockname()[1]
        refused(["sitl", "--scenario", "hover", "--control-port", str(port)], f"--control-port {port}: taken")
    refused(["sitl", "--scenario", "hover", "--control-port", "70000"], "--control-port 70000: allowed 1..65535")


def test_the_bridge_kill_is_refused_through_the_hardware_hal():
    """fs-bridge-kill ends the SITL bridge's link; the hardware HAL has none (its devices fail one by one, and the
    HIL bridge's earlier clock would stop it during the takeoff): refused before any process, naming the faults
    that exist there."""
    refused(["sitl", "--scenario", "fs-bridge-kill", "--hal", "hardware"], "'fs-bridge-kill' ends the SITL bridge's",
            "--hil-fault")


@pytest.mark.parametrize("scenario", ["hover", "transform"])
@pytest.mark.parametrize("pose", ["normal", "transformed"])
def test_a_scenario_names_the_pose_the_description_lacks(files, scenario, pose):
    path = files / f"no_{pose}.yaml"
    refused(["sitl", "--scenario", scenario, "--robot", path], f"scenario '{scenario}' needs the pose '{pose}'",
            str(path))


@pytest.mark.parametrize("scenario, pose", [("singular", "rhombus"), ("fs-servo-stuck", "transformed"),
                                            ("fs-gimbal-stuck", "transformed")])
def test_every_pose_a_scenario_commands_is_checked_before_the_flight(tmp_path, scenario, pose):
    """The six-link description has no `rhombus`: `singular` used to start both processes and die in the driver
    with a Python traceback (ValueError: 'rhombus' is not in list); fs-servo-stuck commands `transformed`."""
    data = yaml.safe_load(open("params/robots/dragon_hex.yaml"))
    data["poses"].pop(pose, None)
    path = tmp_path / f"hex_no_{pose}.yaml"
    path.write_text(yaml.safe_dump(data))
    refused(["sitl", "--scenario", scenario, "--robot", path], f"scenario '{scenario}' needs the pose '{pose}'",
            str(path))


@pytest.mark.parametrize("argv", [["sitl", "--scenario", "hover"], ["sim"], ["fly"]], ids=["sitl", "sim", "fly"])
def test_a_robot_the_sitl_link_cannot_carry_is_refused(files, argv):
    refused(argv + ["--robot", files / "eight.yaml"], "8 links need 16 ESC and 30 servo outputs",
            "at most 16 ESCs and 24 servos")


@pytest.mark.parametrize("option", ["--robot", "--params"])
def test_binary_description_and_parameter_files(files, option):
    text = refused(["sitl", "--scenario", "hover", option, files / "binary.dat"], "binary.dat: not a text")
    assert "NUL byte" in text


@pytest.mark.parametrize("name, needle", [("empty.parm", "no parameters in the file"),
                                          ("comments.parm", "no parameters in the file"),
                                          ("huge.parm", "larger than 1024 KiB")])
def test_empty_and_oversized_parameter_files(files, name, needle):
    refused(["fly", "--params", files / name], f"{name}: {needle}")
    rc, out, err = run_cli("param", "check", files / name)
    assert rc == 1 and needle in out + err
    reg = ParameterRegistry()
    before = reg.values()
    with pytest.raises(ParameterError, match=needle):
        reg.load_file(files / name)
    assert reg.values() == before


def test_an_unknown_name_in_a_parameter_file_changes_nothing(files):
    reg = ParameterRegistry()
    before = reg.values()
    with pytest.raises(ParameterError, match="POS_KP_Q"):
        reg.load_file(files / "one_unknown.parm")
    assert reg.values() == before
    refused(["fly", "--params", files / "one_unknown.parm"], "POS_KP_Q")


@pytest.mark.parametrize("argv, needle", [
    (["sitl", "--scenario", "hover", "--seed", "-1"], "--seed -1: must be a whole number in 0..4294967295"),
    (["sim", "--seed", "-1"], "--seed -1: must be a whole number"),
    (["sim", "--seed", "4294967296"], "--seed 4294967296"),
    (["sim", "--port", "99999"], "--port 99999: must be a port number in 0..65535"),
    (["sim", "--control-port", "-2"], "--control-port -2"),
    (["sim", "--timeout", "-1"], "--timeout -1: must be a positive number"),
    (["sim", "--object-pos", "a,b"], "--object-pos 'a,b': expected X,Y,Z"),
    (["fly", "--sim-port", "99999"], "--sim-port 99999: must be a port number in 1..65535"),
    (["fly", "--sim-port", "0"], "--sim-port 0"),
    (["fly", "--sync-period", "0"], "--sync-period 0: must be a positive number"),
    (["fly", "--frame-timeout", "nan"], "--frame-timeout nan"),
    (["fly", "--connect-timeout", "-5"], "--connect-timeout -5"),
    (["fly", "--gcs", "bogus"], "bogus"),
])
def test_out_of_range_options(argv, needle):
    refused(argv, needle)


@pytest.mark.parametrize("argv,needle", [
    (["hold", "0", "0", "1", "--tolerance", "-1"], "hold: --tolerance -1 m must be a positive number"),
    (["hold", "0", "0", "1", "--tolerance", "nan"], "--tolerance nan"),
    (["manipulate", "--goal", "1,2", "--yaw", "nan"], "yaw nan is not a finite number"),
    (["takeoff", "1", "--wait", "--wait-timeout", "-1"], "--wait-timeout -1: must be a positive number of seconds"),
])
def test_gcs_options_are_refused_before_the_link(argv, needle):
    """Refused before any connection: the link here has no vehicle, and the message is not 'no HEARTBEAT'."""
    refused(["gcs", *argv, "--link", "udpout:127.0.0.1:9", "--connect-timeout", "0.2"], needle)
