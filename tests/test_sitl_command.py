"""The SITL write's kernels (hal/sitl_command.py, EscDriver.duty_into) against the forms they replace (issue 11
item 4): DRAGON_ACTUATOR_COMMAND byte for byte as the shared packer (params/mavlink/wire.py) packs it, and the
duties bit for bit as EscDriver.duty_list computes them, on random commands of every robot description."""
import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from hal.esc import EscDriver
from hal.sitl_command import ACTUATOR_COMMAND_ID, MAX_ESC, MAX_SERVO, PACKET_MAX, pack_actuator_command
from params.mavlink.wire import Packer, decode_packet
from params.robot_description import load_description

DESCS = {name: load_description(f"params/robots/dragon_{name}.yaml") for name in ("quad", "hex", "tri")}


@settings(max_examples=300, deadline=None)
@given(st.integers(0, 255), st.integers(0, 255), st.integers(0, 255), st.integers(0, 2 ** 63 - 1),
       st.integers(0, 2 ** 32 - 1), st.integers(0, 2 ** 32 - 1), st.booleans(),
       st.lists(st.one_of(st.floats(0.0, 1.0), st.sampled_from([0.0, 1.0, 1e-45, 0.1, 2 ** -30])), max_size=MAX_ESC),
       st.lists(st.integers(-32768, 32767), max_size=MAX_SERVO))
def test_pack_actuator_command_is_the_shared_packers_packet(seq, sysid, compid, time_usec, frame_seq, mask, armed,
                                                            duty, counts):
    """Any command in its wire ranges (zeros everywhere too: the truncation down to one byte)."""
    ref = Packer(sysid, compid, seq).pack(ACTUATOR_COMMAND_ID, (
        time_usec, frame_seq, len(duty), len(counts), 1 if armed else 0, mask, duty + [0.0] * (MAX_ESC - len(duty)),
        counts + [0] * (MAX_SERVO - len(counts))))
    buf = np.full(PACKET_MAX, 0xAA, dtype=np.uint8)               # stale bytes must not leak into the packet
    n = pack_actuator_command(buf, seq, sysid, compid, time_usec, frame_seq, mask, armed,
                              np.array(duty, dtype=float), np.array(counts, dtype=np.int64))
    assert bytes(buf[:n]) == ref
    decode_packet(bytearray(ref), 0, len(ref))                     # and it is a valid packet


def test_an_all_zero_command_keeps_one_payload_byte():
    buf = np.zeros(PACKET_MAX, dtype=np.uint8)
    n = pack_actuator_command(buf, 0, 0, 0, 0, 0, 0, False, np.zeros(0), np.zeros(0, dtype=np.int64))
    ref = Packer(0, 0).pack(ACTUATOR_COMMAND_ID, (0, 0, 0, 0, 0, 0, [0.0] * MAX_ESC, [0] * MAX_SERVO))
    assert bytes(buf[:n]) == ref and buf[1] == 1


_thrust = st.one_of(st.floats(-5.0, 60.0), st.sampled_from([0.0, -0.0, 1e-300, 1e6]))


@settings(max_examples=300, deadline=None)
@given(st.sampled_from(sorted(DESCS)), st.data(), st.one_of(st.none(), st.floats(5.0, 30.0)), st.booleans(),
       st.booleans())
def test_duty_into_is_duty_list_bit_for_bit(name, data, voltage, armed, on_ground):
    esc = EscDriver(DESCS[name])
    thrust = data.draw(st.lists(_thrust, min_size=esc.n_modules, max_size=esc.n_modules))
    out = np.full(esc.n_fans, math.nan)
    esc.duty_into(out, np.array(thrust), voltage, armed, on_ground)
    ref = esc.duty_list(np.array(thrust), voltage, armed, on_ground)
    assert out.tolist() == ref


@pytest.mark.parametrize("thrust, voltage, match", [
    ([1.0, math.nan, 1.0, 1.0], 16.0, "non-finite"),
    ([1.0, math.inf, 1.0, 1.0], -1.0, "non-finite"),          # thrust checked before the voltage, as duty_list
    ([1.0, 1.0, 1.0, 1.0], math.nan, "battery voltage"),
    ([1.0, 1.0, 1.0], 16.0, "shape"),
])
def test_duty_into_raises_duty_lists_errors_and_leaves_out_alone(thrust, voltage, match):
    esc = EscDriver(DESCS["quad"])
    out = np.full(esc.n_fans, 0.25)
    with pytest.raises(ValueError, match=match):
        esc.duty_into(out, np.array(thrust), voltage, True, False)
    assert (out == 0.25).all()
