"""The tick sends its actuator command before the work only later ticks use (issue 11 item 4): in lockstep the
bridge steps its physics while the flight process runs the wrench observer and the SITL instrumentation."""
from flightstack.parameters import ParameterRegistry
from params.robot_description import load_description
from tools.sitl.inprocess import InProcessSitl


def test_the_command_is_out_before_the_observer_and_the_sync_window_run():
    s = InProcessSitl(load_description(), ParameterRegistry(), seed=3)
    try:
        v, stats = s.vehicle, s.transport.stats
        seen = []
        observe, window = v.grasp.observe, v._sync_window

        def observe_after_command(*a, **k):
            seen.append(("observe", stats.commands_sent, stats.frames))
            return observe(*a, **k)

        def window_after_command(*a, **k):
            seen.append(("window", stats.commands_sent, stats.frames))
            return window(*a, **k)

        v.grasp.observe, v._sync_window = observe_after_command, window_after_command
        from flightstack.link.transport import open_transport
        from flightstack.runtime.sync import SyncPoint, SyncTransport
        sync_transport = SyncTransport(open_transport("udpout:127.0.0.1:9"))
        v.sync = SyncPoint(sync_transport, 0.1)
        s.run_for(0.2)
        sync_transport.inner.close()
    finally:
        s.close()
    assert {name for name, _, _ in seen} == {"observe", "window"} and len(seen) >= 2 * 19
    assert all(sent == frames for _, sent, frames in seen)      # this frame's command already sent
