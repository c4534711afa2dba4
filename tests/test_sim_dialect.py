"""The committed dialect module is exactly what mavgen produces from dragon.xml (with the pinned pymavlink)."""
from tools.gen_dialect import MODULE, generate_source


def test_regenerating_the_dialect_changes_nothing():
    assert MODULE.read_text() == generate_source(), "run `python -m tools.gen_dialect` and commit the result"


def test_dialect_has_the_sitl_messages_with_private_ids():
    from params.mavlink import dragon as mavlink
    for name, msg_id in [("DRAGON_ACTUATOR_COMMAND", 50000), ("DRAGON_SERVO_STATE", 50001),
                         ("DRAGON_SIM_FRAME", 50002), ("DRAGON_OBJECT_POSE", 50003), ("DRAGON_GROUND_TRUTH", 50004)]:
        assert getattr(mavlink, f"MAVLINK_MSG_ID_{name}") == msg_id
    assert mavlink.MAVLINK_MSG_ID_ODOMETRY == 331  # common.xml is included
