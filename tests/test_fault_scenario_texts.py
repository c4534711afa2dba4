"""Which STATUSTEXT a fault scenario takes as the failsafe's reaction (tools/sitl/fault_scenarios.failsafe_says):
only a failsafe's own text naming the fault, whatever it says of it; a pre-arm reason or a HAL fault text that
names the same device after the landing is not a reaction."""
from tools.sitl.fault_scenarios import FAULTS, failsafe_says

SERVO = next(f for f in FAULTS if f.name == "fs-servo-stuck")


def test_every_text_of_the_servo_failsafe_names_the_servo():
    # the three ways the servo failsafe fires (failsafe.Failsafes._servo_problem), as fire() formats them
    for what in ("servo error flag", "servo of joint 1 stuck (0.23 rad off)", "servo of joint 3 overloaded (6.9 Nm)"):
        assert failsafe_says(SERVO.expect, f"Failsafe: {what}, landing"), what


def test_texts_that_are_not_the_failsafes_reaction_do_not_count():
    for text in ("PreArm: servo overloaded", "HAL servo: servo id 1: hardware error: overload",
                 "Transform to 'transformed' (10.6 s)", "Failsafe: battery low (20.0 V), landing"):
        assert not failsafe_says(SERVO.expect, text), text
    assert failsafe_says("sensor link lost", "Failsafe: sensor link lost (the SITL bridge closed the link), "
                                             "stopping armed")



def test_the_stuck_servo_is_one_the_transformation_moves():
    """fs-servo-stuck freezes a servo the transformation moves by enough for the tracking check to see it, whatever
    the robot: joint 1 on the robots of the repository; on a chain whose first joint does not move, another."""
    from params.robot_description import load_description
    from tools.sitl.fault_scenarios import STUCK_TRAVEL_MIN, stuck_joint, stuck_servo_events
    for robot in ("dragon_quad", "dragon_hex", "dragon_tri"):
        desc = load_description(f"params/robots/{robot}.yaml")
        assert stuck_joint(desc) == 0, robot
        assert stuck_servo_events(desc) == ("0:servo_stuck:0",)

    class Pose:
        def __init__(self, q):
            self.q = q

    class Desc:
        poses = {"normal": Pose([0.0, 1.0, 0.0, 0.0]), "transformed": Pose([0.0, 1.1, 0.0, -0.5])}
    assert stuck_joint(Desc()) == 3                        # the first that travels STUCK_TRAVEL_MIN or more
    Desc.poses["transformed"] = Pose([0.0, 1.3, 0.0, 0.1])
    assert stuck_joint(Desc()) == 1 and 0.3 < STUCK_TRAVEL_MIN   # none does: the one that travels most
