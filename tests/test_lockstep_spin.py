"""The lockstep partners' poll-or-block choice (params/lockstep_spin.py) and its use by the SITL transport."""
import threading
import time

import pytest

from params.lockstep_spin import SLACK, LockstepSpin, runnable_tasks


class Samples:
    """A scripted /proc/loadavg: the next runnable count each call (None: the kernel does not say)."""

    def __init__(self, values):
        self.values, self.calls = list(values), 0

    def __call__(self):
        v = self.values[min(self.calls, len(self.values) - 1)]
        self.calls += 1
        return v


def test_polls_while_only_the_two_partners_run_and_blocks_once_others_want_the_cpus():
    s = LockstepSpin(0.003, cpus=2, every=1, sample=Samples([2] * 20 + [6] * 40 + [2] * 40))
    got = [s.spin_s() for _ in range(100)]
    assert got[:20] == [0.003] * 20                  # two runnable tasks on two CPUs: poll
    assert got[30:60] == [0.0] * 30                  # six runnable: block at once
    assert got[-10:] == [0.003] * 10                 # free again: poll again
    assert s.contended_waits == sum(1 for g in got if g == 0.0)


def test_one_busy_moment_does_not_flip_it_a_sustained_one_does():
    s = LockstepSpin(0.01, cpus=2, every=1, sample=Samples([2, 2, 2, 4, 2, 2, 2, 2]))
    assert all(s.spin_s() == 0.01 for _ in range(8))  # mean 2.4 at the spike, within cpus + SLACK
    assert 2.0 < s.mean <= 2.0 + SLACK
    s = LockstepSpin(0.01, cpus=2, every=1, sample=Samples([2] + [3] * 12))
    got = [s.spin_s() for _ in range(13)]
    assert got[1] == 0.01 and got[-1] == 0.0          # a third task running for good: blocks within ~10 samples


def test_samples_only_every_nth_wait():
    samples = Samples([2])
    s = LockstepSpin(0.003, cpus=2, every=10, sample=samples)
    for _ in range(35):
        s.spin_s()
    assert samples.calls == 4                         # waits 1, 11, 21, 31 (every=10 given)


def test_no_poll_on_one_cpu_or_when_configured_off_and_kept_without_a_kernel_figure():
    assert LockstepSpin(0.003, cpus=1, every=1, sample=Samples([1])).spin_s() == 0.0
    assert LockstepSpin(0.0, cpus=2, every=1, sample=Samples([1])).spin_s() == 0.0
    s = LockstepSpin(0.003, cpus=2, every=1, sample=Samples([None]))
    assert [s.spin_s() for _ in range(3)] == [0.003] * 3 and s.mean is None


def test_runnable_tasks_reads_the_fourth_field_of_loadavg(tmp_path):
    p = tmp_path / "loadavg"
    p.write_text("3.45 2.98 1.88 5/312 12345\n")
    assert runnable_tasks(str(p)) == 5
    p.write_text("garbage\n")
    assert runnable_tasks(str(p)) is None
    assert runnable_tasks(str(tmp_path / "missing")) is None
    real = runnable_tasks()
    assert real is None or real >= 1                  # this test itself is running


def test_sitl_transport_blocks_at_once_on_a_contended_machine_and_still_gets_the_frame():
    """use_lockstep's poll is given up while contended: a 60 ms wait for a late frame costs the waiting thread
    (almost) no CPU time, and the frame sent meanwhile is delivered."""
    from tests.test_hal_sitl import FakeBridge
    bridge = FakeBridge()
    from hal.sitl import SitlTransport
    hal = SitlTransport(port=bridge.port)
    hal.connect(2.0)
    bridge.accept()
    try:
        hal.use_lockstep(0.5)
        hal._spin = LockstepSpin(0.5, cpus=2, every=1, sample=Samples([8]))
        timer = threading.Timer(0.06, bridge.send, args=(bridge.frame_bytes(1),))
        timer.start()
        c0 = time.thread_time()
        f = hal.next_frame(2.0)
        cpu = time.thread_time() - c0
        timer.join()
        assert f.frame_seq == 1
        assert cpu < 0.03, f"waited polling: {cpu * 1e3:.1f} ms of CPU for a 60 ms wait"
        assert hal._spin.contended_waits >= 1
    finally:
        hal.close()
        bridge.close()


if __name__ == "__main__":
    pytest.main([__file__, "-q"])
