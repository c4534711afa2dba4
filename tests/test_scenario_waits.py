"""A scenario's waits in flight end when the vehicle disarms (a failsafe landed it): the transform, grasp and
plate waits fail at once with the failsafe's text instead of waiting out their 120 s (tools/sitl/scenario_core.py
ScenarioContext.wait_until). The driver is a stand-in: one generator step per 0.1 s sync marker."""
from types import SimpleNamespace

import pytest

from tools.sitl.scenario_core import ScenarioContext, ScenarioFailed


def fake_ctx(mode="TRANSFORM"):
    view = SimpleNamespace(mode=mode, armed=True, texts=[])
    return ScenarioContext(gcs=SimpleNamespace(now=0.0, view=view), pose_names=["normal", "transformed"])


def run(ctx, gen, on_step, steps=2000):
    """Step `gen` as the driver does (one step per marker); on_step(k) changes the fake vehicle at step k."""
    for k in range(steps):
        on_step(k)
        next(gen)
        ctx.gcs.now += 0.1
    raise AssertionError("the wait did not end")


def landed_by_failsafe_at(ctx, k_fault):
    def on_step(k):
        if k == k_fault:
            ctx.gcs.view.texts.append((ctx.now, 2, "Failsafe: thrust loss on module 2 (48 % left), landing"))
            ctx.gcs.view.mode = "LAND"
        if k == k_fault + 30:
            ctx.gcs.view.mode, ctx.gcs.view.armed = "DISARMED", False
            ctx.gcs.view.texts.append((ctx.now, 6, "Landed, disarmed"))
    return on_step


def test_a_flight_wait_ends_when_a_failsafe_has_disarmed_the_vehicle():
    ctx = fake_ctx()
    wait = ctx.wait_until(lambda: ctx.mode == "HOVER", 120.0, "the transformation to 'transformed'", disarm_ends=True)
    with pytest.raises(ScenarioFailed) as e:
        run(ctx, wait, landed_by_failsafe_at(ctx, 35))
    assert str(e.value) == ("disarmed while waiting for the transformation to 'transformed' "
                            "(Failsafe: thrust loss on module 2 (48 % left), landing)")
    assert ctx.now == pytest.approx(6.5)       # the marker after the disarm, not 120 s


def test_a_wait_that_may_see_a_disarm_still_times_out_as_before():
    ctx = fake_ctx()
    wait = ctx.wait_until(lambda: ctx.mode == "HOVER", 5.0, "the transformation to 'transformed'")
    with pytest.raises(ScenarioFailed, match=r"timed out after 5 s waiting for the transformation .*mode DISARMED"):
        run(ctx, wait, landed_by_failsafe_at(ctx, 3))


@pytest.mark.parametrize("call", ["transform", "singular"])
def test_the_scenarios_transform_waits_end_on_a_disarm(call):
    """The transform and singular scenarios' own waits: in TRANSFORM, a failsafe lands and disarms the robot."""
    from params.mavlink import dragon as mavlink
    from tools.sitl import scenario_core
    ctx = fake_ctx(mode="DISARMED")
    v = ctx.gcs.view
    v.armed, v.prearm_ok = False, True
    ctx.pose_names = ["normal", "rhombus", "transformed"]
    started = {}

    def command(cmd, *params):           # the fake vehicle: accepts at once and does what it was told
        if cmd == mavlink.MAV_CMD_COMPONENT_ARM_DISARM:
            v.armed, v.mode = True, "IDLE"
        elif cmd == mavlink.MAV_CMD_NAV_TAKEOFF:
            v.mode = "HOVER"
        elif cmd == mavlink.MAV_CMD_DRAGON_TRANSFORM:
            v.mode, started["t"] = "TRANSFORM", ctx.now
        return SimpleNamespace(result=mavlink.MAV_RESULT_ACCEPTED)
    ctx.gcs.command = command
    gen = getattr(scenario_core, call)(ctx, {"altitude": 1.0, "duration": 5.0, "desc": None})
    fault = {}

    def on_step(k):
        if "t" in started and "k" not in fault and ctx.now >= started["t"] + 0.5:
            fault["k"] = k
        if "k" in fault:
            landed_by_failsafe_at(ctx, fault["k"])(k)
    with pytest.raises(ScenarioFailed, match=r"^disarmed while waiting for the transformation to "
                                             r"'(transformed|rhombus)' \(Failsafe: thrust loss"):
        run(ctx, gen, on_step)
    assert ctx.now - started["t"] < 5.0        # 0.5 s to the fault, 3 s landing, then the next marker
