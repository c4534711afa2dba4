"""The SITL write in one kernel call (hal/sitl_write.py, SitlTransport._write_fast) against its oracle, the drivers'
path it bypasses (`_write_drivers`: EscDriver.duty_into, ServoDriver.convert, pack_actuator_command): on random
set-points, finite or not, of the right shapes or not, at any battery voltage, the same bytes on the wire, the same
errors and the same driver state (duties, counts, clamped flags, telemetry, sequence numbers)."""
import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from hal.interface import ActuatorSetpoint
from hal.sitl import SitlTransport
from hal.types import BatteryState, SensorFrame
from params.robot_description import load_description

DESC = load_description()
NR, NJ, NL = DESC.n_rotors, DESC.n_joints, DESC.n_links


class _Wire:
    """A socket that keeps what is sent."""
    def __init__(self):
        self.sent = []

    def send(self, data):
        self.sent.append(bytes(data))
        return len(data)

    def close(self):
        pass


def _transport(fast: bool) -> SitlTransport:
    t = SitlTransport(desc=DESC)
    t._sock = _Wire()
    if not fast:
        t._write_fast = lambda sp, frame: False
    return t


def _state(t: SitlTransport):
    return (t._sock.sent, t._duty.tolist(), t.esc_duty.tolist(), t.servo._counts.tolist(), t.servo.clamped.tolist(),
            t._packer.seq, t.stats.commands_sent)


VALUE = st.one_of(st.floats(-3.0, 3.0), st.floats(-3.0, 3.0), st.floats(allow_nan=True, allow_infinity=True))
THRUST = st.one_of(st.floats(0.0, 40.0), st.floats(-5.0, 60.0), st.floats(allow_nan=True, allow_infinity=True))


def _vector(n, values):
    return st.one_of(st.lists(values, min_size=n, max_size=n).map(np.array),
                     st.lists(values, min_size=n, max_size=n),                               # a list
                     st.lists(values, min_size=n + 1, max_size=n + 1).map(np.array),         # a wrong length
                     st.lists(st.integers(-2, 2), min_size=n, max_size=n).map(np.array))    # int64


@st.composite
def _set(draw):
    clean = draw(st.booleans())
    vec = (lambda n, v: st.lists(st.floats(-3.0, 3.0) if v is VALUE else st.floats(0.0, 40.0), min_size=n,
                                 max_size=n).map(np.array)) if clean else _vector
    thrust, q, phi, theta = draw(vec(NR, THRUST)), draw(vec(NJ, VALUE)), draw(vec(NL, VALUE)), draw(vec(NL, VALUE))
    torque = draw(st.sampled_from([(True, True), (False, True), (True, [True, False] * NL), ([True] * 3, True)]))
    return ActuatorSetpoint(thrust, phi, theta, q, draw(st.booleans()), draw(st.booleans()), *torque)


@settings(max_examples=300, deadline=None)
@given(st.lists(st.tuples(_set(), st.one_of(st.none(), st.floats(10.0, 26.0), st.just(math.nan), st.just(-1.0)),
                          st.integers(0, 2 ** 40)), min_size=1, max_size=4))
def test_write_by_one_kernel_is_the_drivers_write(steps):
    fast, ref = _transport(True), _transport(False)
    for sp, voltage, t_us in steps:
        battery = BatteryState(0.0, voltage, 1.0, 0.5) if voltage is not None else None
        frame = SensorFrame(t_us * 1e-6, 7, 0.01, True, battery=battery)
        errors = []
        for t in (fast, ref):
            t._delivered = frame
            try:
                t.write(sp)
                errors.append(None)
            except ValueError as e:
                errors.append(str(e))
        assert errors[0] == errors[1]
        assert _state(fast) == _state(ref)


def test_the_fast_write_is_taken_for_the_controllers_set():
    """The controller's set (float64 arrays of the drivers' shapes, finite) goes the kernel's way."""
    t = _transport(True)
    t._delivered = SensorFrame(1.0, 100, 0.01, True, battery=BatteryState(1.0, 24.0, 1.0, 0.9))
    sp = ActuatorSetpoint(np.full(NR, 9.0), np.zeros(NL), np.zeros(NL), np.zeros(NJ), True, False)
    assert t._write_fast(sp, t._delivered) and len(t._sock.sent) == 1
    with pytest.raises(ValueError):
        t.write(ActuatorSetpoint(np.full(NR, math.nan), np.zeros(NL), np.zeros(NL), np.zeros(NJ), True, False))
    assert len(t._sock.sent) == 1
