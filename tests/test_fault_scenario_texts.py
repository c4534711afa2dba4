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

