"""FS_GIMBAL_ERR: a gimbal servo that does not follow its command (still, its measured angle beyond FS_GIMBAL_ERR from
the angle commanded on the tick before, for FS_SERVO_T, in flight) is the servo failsafe, named by gimbal and axis;
a short lag, a servo moving to catch up with a commanded jump, the ground, or FS_GIMBAL_ERR 0 are not. And
`stuck_gimbal` picks the servo fs-gimbal-stuck freezes."""
import numpy as np
import pytest

from flightstack.link.modes import FlightMode
from params.robot_description import load_description
from tools.sitl.fault_scenarios import stuck_gimbal

from .test_runtime_failsafe import DT, Plant


class GimbalPlant(Plant):
    """The failsafe plant with gimbal servos: measured = commanded + `offset` (per link, roll and pitch), reading
    `rate` (rad/s; None: the servo states report none)."""

    def __init__(self, **sets):
        super().__init__(**sets)
        n = self.desc.n_links
        self.cmd_roll, self.cmd_pitch = np.full(n, 0.1), np.full(n, -0.2)
        self.off_roll, self.off_pitch = np.zeros(n), np.zeros(n)
        self.rate_roll, self.rate_pitch = np.zeros(n), np.zeros(n)

    def inputs(self):
        inp = super().inputs()
        inp.gimbal_roll_cmd, inp.gimbal_pitch_cmd = self.cmd_roll.copy(), self.cmd_pitch.copy()
        inp.gimbal_roll, inp.gimbal_pitch = self.cmd_roll + self.off_roll, self.cmd_pitch + self.off_pitch
        inp.gimbal_roll_rate, inp.gimbal_pitch_rate = self.rate_roll.copy(), self.rate_pitch.copy()
        return inp


def servo_t(p):
    return int(round(p.registry.get("FS_SERVO_T") / DT))


@pytest.mark.parametrize("axis,link,off", [("roll", 2, 0.3), ("pitch", 0, -0.45)])
def test_a_gimbal_off_its_command_for_fs_servo_t_lands_naming_it(axis, link, off):
    p = GimbalPlant()
    p.hover()
    getattr(p, f"off_{axis}")[link] = off
    p.tick(servo_t(p) - 3)
    assert p.c.mode == FlightMode.HOVER
    p.tick(5)
    assert p.c.mode == FlightMode.LAND
    assert p.failsafe_texts()[0] == f"Failsafe: servo of gimbal {link + 1} {axis} stuck ({abs(off):.2f} rad off), landing"


def test_a_short_lag_the_bound_itself_the_ground_and_zero_are_not_a_stuck_gimbal():
    p = GimbalPlant()
    p.hover()
    for _ in range(3):                      # lagging for less than FS_SERVO_T, three times
        p.off_pitch[1] = 0.5
        p.tick(servo_t(p) - 10)
        p.off_pitch[1] = 0.0
        p.tick(5)
    p.off_roll[:] = p.registry.get("FS_GIMBAL_ERR") - 1e-6     # at the bound: not beyond it
    p.tick(3 * servo_t(p))
    p.off_roll[:] = 0.0
    p.off_pitch[2], p.rate_pitch[2] = 0.8, -3.0                 # far off but moving: catching up, not stuck
    p.tick(3 * servo_t(p))
    p.off_pitch[2], p.rate_pitch[2] = 0.0, 0.0
    assert p.c.mode == FlightMode.HOVER and not p.failsafe_texts()
    q = GimbalPlant(FS_GIMBAL_ERR=0.0)
    q.hover()
    q.off_roll[0] = 2.0
    q.tick(3 * servo_t(q))
    assert q.c.mode == FlightMode.HOVER and not q.failsafe_texts()
    g = GimbalPlant()                        # armed on the ground, a gimbal off: nothing in flight to protect
    g.tick(5)
    assert g.c.arm(False).ok
    g.off_pitch[0] = 1.0
    g.tick(3 * servo_t(g))
    assert g.c.mode == FlightMode.IDLE and not g.failsafe_texts()


def test_a_gimbal_far_off_and_still_while_another_moves_is_found():
    p = GimbalPlant()
    p.hover()
    p.off_roll[0], p.rate_roll[0] = 1.0, 4.0      # the larger gap, moving
    p.off_roll[3], p.rate_roll[3] = 0.3, 0.15     # a smaller one, still (one encoder count of jitter)
    p.tick(servo_t(p) + 3)
    assert p.failsafe_texts() == ["Failsafe: servo of gimbal 4 roll stuck (0.30 rad off), landing"]


def test_no_gimbal_states_or_no_command_yet_is_no_check():
    p = GimbalPlant()
    p.hover()
    real = p.inputs

    def without():
        inp = real()
        inp.gimbal_roll_cmd = inp.gimbal_pitch_cmd = None
        inp.gimbal_roll = inp.gimbal_pitch = None
        return inp
    p.inputs = without
    p.tick(3 * servo_t(p))
    assert p.c.mode == FlightMode.HOVER and not p.failsafe_texts()


@pytest.mark.parametrize("robot,expect", [(None, (10, 2, "roll")), ("params/robots/dragon_hex.yaml", (14, 2, "roll")),
                                          ("params/robots/dragon_tri.yaml", (9, 2, "pitch"))])
def test_stuck_gimbal_is_the_servo_whose_hover_angle_the_transform_changes_most(robot, expect):
    desc = load_description(robot)
    servo, link, axis, change = stuck_gimbal(desc)
    assert (servo, link, axis) == expect and change > 0.5       # well past FS_GIMBAL_ERR: the check sees it
    assert servo == desc.n_joints + 2 * link + (axis == "pitch")
