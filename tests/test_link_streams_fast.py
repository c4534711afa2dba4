"""StreamSchedule.due's fast path (nothing due before the earliest phased stream: no scan, issue 11 item 4) gives
the schedule of the full scan on every call, whatever the rate changes and clock resets in between."""
import math

from hypothesis import given, settings, strategies as st

from flightstack.link.streams import StreamSchedule

IDS = (0, 30, 31, 32, 33)
_op = st.one_of(
    st.tuples(st.just("tick"), st.floats(0.0, 0.05)),
    st.tuples(st.just("default"), st.sampled_from(IDS), st.sampled_from([0.0, 0.5, 2.0, 10.0, 50.0, 100.0])),
    st.tuples(st.just("interval"), st.sampled_from(IDS), st.sampled_from([-1, 0, 10_000, 100_000, 2_000_000])),
    st.tuples(st.just("reset"), st.floats(0.0, 1.0)))


def _full_scan(schedule: StreamSchedule, now: float) -> list:
    schedule._earliest = -math.inf        # the fast path off: the scan runs on every call
    return schedule.due(now)


@settings(max_examples=200, deadline=None)
@given(st.lists(_op, min_size=1, max_size=300))
def test_due_with_fast_path_is_the_full_scan(ops):
    rates = {0: 1.0, 30: 10.0, 31: 10.0, 32: 4.0, 33: 0.5}
    fast, full = StreamSchedule(rates), StreamSchedule(rates)
    now = 0.0
    for op in ops:
        if op[0] == "tick":
            now += op[1]
            assert fast.due(now) == _full_scan(full, now)
        elif op[0] == "default":
            fast.set_default_hz(op[1], op[2])
            full.set_default_hz(op[1], op[2])
        elif op[0] == "interval":
            fast.set_interval_us(op[1], op[2])
            full.set_interval_us(op[1], op[2])
        else:                                  # the vehicle clock goes back (a new SITL run)
            now = op[1] * now
            assert fast.due(now) == _full_scan(full, now)
    assert fast._next == full._next


def test_due_every_tick_of_ten_seconds_matches_the_full_scan():
    rates = {0: 2.0, 30: 10.0, 31: 10.0, 32: 4.0, 33: 0.2}
    fast, full = StreamSchedule(rates), StreamSchedule(rates)
    sent = 0
    for k in range(1000):
        a = fast.due(0.01 * k)
        assert a == _full_scan(full, 0.01 * k)
        sent += len(a)
    assert sent > 200          # the streams did run (26.2 messages/s over 10 s)
