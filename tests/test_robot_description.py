"""Robot description loading: defaults of the paper, round trip, and every kind of bad input refused atomically."""
import copy
import math

import pytest
import yaml

from params.robot_description import (
    DEFAULT_ROBOT,
    DescriptionError,
    MassBody,
    Payload,
    chain_description,
    description_from_dict,
    description_to_dict,
    load_description,
    raw_description,
)


def test_quad_matches_table1():
    d = load_description()
    assert d.n_links == 4 and d.n_joints == 6
    assert d.total_mass == pytest.approx(7.6)
    assert all(l.length == pytest.approx(0.42) for l in d.links)
    assert d.rotor.thrust_max == 30.0 and d.joint_servo.max_torque == 7.0 and d.joint_servo.max_speed == 0.31
    assert all(e.radius == 0.03 for e in d.end_effectors) and len(d.end_effectors) == 2
    # eq 15: I_phi = 2 m_rotor l^2
    g = d.links[0].gimbal
    assert g.roll_inertia_eq15 == pytest.approx(2 * 0.195 * (0.1115 ** 2 + 0.037 ** 2))


def test_named_poses():
    d = load_description()
    assert d.pose("normal").q == pytest.approx((0, math.pi / 2) * 3)
    assert d.pose("transformed").q == pytest.approx((-0.6, -math.pi / 2, -0.6, 0, 0, math.pi / 2))
    assert d.pose("grasp_open").q == pytest.approx((0, math.pi / 4, 0, math.pi / 2, 0, math.pi / 4))
    assert d.pose("vertical").body_rpy == pytest.approx((-math.pi / 2, 0, 0))
    assert d.pose("rhombus").body_rpy == pytest.approx((-math.pi / 2, math.pi / 4, 0))
    with pytest.raises(DescriptionError, match="known poses: grasp_open, normal, rhombus, straight, transformed"):
        d.pose("banana")


def test_round_trip_through_yaml(tmp_path):
    d = load_description()
    out = tmp_path / "rt.yaml"
    out.write_text(yaml.safe_dump(description_to_dict(d)))
    d2 = load_description(out)
    assert description_to_dict(d2) == description_to_dict(d)
    assert d2.poses == d.poses


def test_chain_generic_in_n():
    d6 = chain_description(6)
    assert d6.n_links == 6 and d6.n_joints == 10 and len(d6.pose("normal").q) == 10


def test_payload_add_remove():
    d = load_description()
    d2 = d.with_payload(Payload("box", 3, MassBody(0.32, (0.45, 0, 0), (1e-3,) * 3 + (0, 0, 0))))
    assert d2.total_mass == pytest.approx(7.92) and d.total_mass == pytest.approx(7.6)
    assert d2.without_payload("box").total_mass == pytest.approx(7.6)
    with pytest.raises(DescriptionError, match="already attached"):
        d2.with_payload(d2.payloads[0])
    with pytest.raises(DescriptionError, match="no payload named"):
        d.without_payload("box")


def _bad(mutate):
    data = raw_description()
    mutate(data)
    return data


BAD_CASES = [
    ("missing key", lambda d: d["rotor"].pop("thrust_max"), r"key 'rotor.thrust_max' is missing"),
    ("unknown key", lambda d: d["rotor"].update(thrust_maxx=3), r"'rotor.thrust_maxx'.*known keys"),
    ("wrong type", lambda d: d["rotor"].update(thrust_max="lots"), r"'rotor.thrust_max': value 'lots'.*a number"),
    ("out of range", lambda d: d["rotor"].update(thrust_max=-1), r"'rotor.thrust_max': value -1.*\(0.0, 1000.0\]"),
    ("negative mass", lambda d: d["links"][2].update(mass=-0.5), r"'links\[2\].mass': value -0.5"),
    ("bad vector", lambda d: d["links"][0].update(com=[0, 0]), r"'links\[0\].com'.*list of 3 numbers"),
    ("joint count", lambda d: d["joints"].pop(), r"'joints'.*exactly 3 joints"),
    ("pose length", lambda d: d["poses"]["normal"].update(q=[0, 1]), r"'poses.normal.q'.*list of 6 numbers"),
    ("pose past limit", lambda d: d["poses"]["normal"].update(q=[0, 1.7, 0, 0, 0, 0]), r"within the joint limits"),
    ("limits order", lambda d: d["joint_defaults"].update(pitch_limit=[1, -1]), r"lower < upper"),
    ("thrust order", lambda d: d["rotor"].update(thrust_min=40), r"less than thrust_max"),
    ("too few links", lambda d: d.update(links=d["links"][:1]), r"at least 2 links"),
    ("bad expression", lambda d: d["poses"]["normal"].update(q=[0, "pi/", 0, 0, 0, 0]), r"poses.normal.q"),
    ("bad esc", lambda d: d["esc"].update(references=[]), r"esc.references"),
    ("thrust beyond the fans", lambda d: d["rotor"].update(thrust_max=40),
     r"'rotor.thrust_max': value 40.*2 fan\(s\) give at full duty, 32.8 N"),
    ("mixed fan counts", lambda d: d["links"][1].update(gimbal={"fans": {"count": 1}}),
     r"'links\[1\].gimbal.fans.count': value 1.*same fan count in every link \(2"),
]


@pytest.mark.parametrize("name,mutate,message", BAD_CASES, ids=[c[0] for c in BAD_CASES])
def test_bad_description_refused_with_clear_message(name, mutate, message):
    data = _bad(mutate)
    before = copy.deepcopy(data)
    with pytest.raises(DescriptionError, match=message) as exc:
        description_from_dict(data, "robot.yaml")
    assert str(exc.value).startswith("robot.yaml: ")
    assert data == before  # validation never mutates its input


def test_malformed_yaml_names_line(tmp_path):
    p = tmp_path / "broken.yaml"
    p.write_text(DEFAULT_ROBOT.read_text().replace("rotor:\n", "rotor: [\n", 1))
    with pytest.raises(DescriptionError, match=r"broken.yaml: line \d+: malformed YAML"):
        load_description(p)


def test_missing_file():
    with pytest.raises(DescriptionError, match="cannot read"):
        load_description("/nonexistent/robot.yaml")
