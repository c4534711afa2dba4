"""The servos' own trajectory: each servo follows the target it received `delay` seconds ago, approached at no
more than its speed limit. Per period the simulator asks for the setpoints of every physics step.

The targets are kept as a short history (time received, target angles), trimmed to what the longest delay can
still reach. The usual case (the effective target of every servo constant over the period) is a few numpy calls
on the (physics steps x servos) block; a delayed target landing mid-period splits the period into segments.
"""
from __future__ import annotations

import bisect
import math

import numpy as np


class ServoTrajectory:
    """Delay and speed limit of every servo (wire order), for periods of `n_sub` physics steps of `dt`."""

    def __init__(self, delay: np.ndarray, speed_limit: np.ndarray, dt: float, n_sub: int):
        self.delay = np.asarray(delay, dtype=float)
        self.dt, self.n_sub = dt, n_sub
        self.period = n_sub * dt
        self.max_delay = float(self.delay.max())
        # largest move after j + 1 physics steps, per servo, and its negative (constant per simulator)
        self.slew = dt * np.arange(1, n_sub + 1)[:, None] * np.asarray(speed_limit, dtype=float)
        self.neg_slew = -self.slew
        # servos sharing a delay: (delay, their indices)
        self.groups = [(float(k), np.flatnonzero(self.delay == k)) for k in np.unique(self.delay)]
        self._clipped = np.empty_like(self.slew)
        self.reset(np.zeros(len(self.delay)))

    def reset(self, angles: np.ndarray) -> None:
        """Servos at rest at `angles`, with those as the target ever since."""
        self.setpoint = np.array(angles, dtype=float)  # after the speed limit, at the end of the last period
        self.times = [-math.inf]  # when each target was received, ascending
        self.targets = [self.setpoint.copy()]

    def receive(self, t0: float, target: np.ndarray) -> None:
        """Record the targets received at t0 (a change only), forgetting what no delay can reach any more."""
        if bool((target == self.targets[-1]).all()):
            return
        self.times.append(t0)
        self.targets.append(target)
        # keep the entries newer than the horizon and the last one before it
        horizon = t0 - self.max_delay - self.period
        k = bisect.bisect_right(self.times, horizon) - 1
        if k > 0:
            del self.times[:k]
            del self.targets[:k]

    def setpoints(self, t0: float, enabled: np.ndarray | None, angles: np.ndarray | None, out: np.ndarray) -> None:
        """Fill `out` (n_sub x servos) with the per-physics-step setpoints of the period starting at t0. A limp
        servo's (not `enabled`) setpoint follows its measured angle (`angles`; both None: all enabled)."""
        sp = self.setpoint if enabled is None else np.where(enabled, self.setpoint, angles)
        t_last = t0 + self.dt * (self.n_sub - 1)
        times, bisect_right = self.times, bisect.bisect_right
        index = []  # per delay group: the history entry in effect, when it is the same over the whole period
        for k, _ in self.groups:
            i0 = bisect_right(times, t0 - k + 1e-9) - 1
            if i0 != bisect_right(times, t_last - k + 1e-9) - 1:
                self._segmented(t0, sp, out)
                break
            index.append(max(i0, 0))
        else:  # the usual case: one effective target per servo over the whole period
            row = self.targets[index[0]]
            if index.count(index[0]) != len(index):
                row = row.copy()
                for (_, cols), i in zip(self.groups[1:], index[1:]):
                    row[cols] = self.targets[i][cols]
            clipped = self._clipped  # clip(row - sp, -slew, slew), in place
            np.minimum(np.maximum(row - sp, self.neg_slew, out=clipped), self.slew, out=clipped)
            np.add(sp, clipped, out=out)
        self.setpoint = out[-1].copy() if enabled is None else np.where(enabled, out[-1], angles)

    def _segmented(self, t0: float, sp: np.ndarray, out: np.ndarray) -> None:
        """A new target takes effect inside the period: constant-target segments, each slewed from where the
        last one ended."""
        if len(self.groups) == 1 and self._one_change(t0, sp, out):
            return
        hist_t = np.array(self.times)
        hist_v = np.array(self.targets)
        times = t0 + self.dt * np.arange(self.n_sub)
        eff = np.empty((self.n_sub, len(sp)))
        for k, cols in self.groups:
            idx = np.searchsorted(hist_t, times - k + 1e-9, side="right") - 1
            eff[:, cols] = hist_v[np.maximum(idx, 0)][:, cols]
        bounds = [0, *(np.flatnonzero(np.any(eff[1:] != eff[:-1], axis=1)) + 1), self.n_sub]
        for j, j1 in zip(bounds[:-1], bounds[1:]):
            steps = self.slew[:j1 - j]
            out[j:j1] = sp + np.clip(eff[j] - sp, -steps, steps)
            sp = out[j1 - 1]

    def _one_change(self, t0: float, sp: np.ndarray, out: np.ndarray) -> bool:
        """The common segmented case (every servo shares one delay, one new target lands inside the period) as two
        slews, the same rows `_segmented`'s general path gives; False when the case does not apply."""
        k = self.groups[0][0]
        times = self.times
        i0 = max(bisect.bisect_right(times, t0 - k + 1e-9) - 1, 0)
        t_last = t0 + self.dt * (self.n_sub - 1)
        i1 = bisect.bisect_right(times, t_last - k + 1e-9) - 1
        if i1 != i0 + 1:
            return False
        # first step s with t0 + s dt >= times[i1] + k - 1e-9 (np.searchsorted's side="right" test)
        j = math.ceil((times[i1] + k - 1e-9 - t0) / self.dt)
        while j > 0 and t0 + self.dt * (j - 1) - k + 1e-9 >= times[i1]:
            j -= 1
        while j < self.n_sub and t0 + self.dt * j - k + 1e-9 < times[i1]:
            j += 1
        if j > 0:
            np.add(sp, np.clip(self.targets[i0] - sp, self.neg_slew[:j], self.slew[:j]), out=out[:j])
            sp = out[j - 1]
        if j < self.n_sub:
            n = self.n_sub - j
            np.add(sp, np.clip(self.targets[i1] - sp, self.neg_slew[:n], self.slew[:n]), out=out[j:])
        return True
