"""The manipulate sequence (paper sec. 5.3, Appendix E): approach the plate, touch it, move it to its goal pose,
back off and hover; driven by MAV_CMD_DRAGON_MANIPULATE and run by the commander in HOVER.

Phases (DRAGON_MANIPULATION_STATUS.phase): 0 idle, 1 approach, 2 contact, 3 move, 4 reset (backing off), 5 done.

- approach: the contact and pre-contact points are planned from the object's motion-capture pose every planning
  step (approach.plan_approach; "planned in realtime according to the object pose"); the end effector goes to the
  pre-contact point, `MANIP_STANDOFF` back along the touched face's normal.
- contact: it closes in on the contact point (both at MANIP_APP_SPEED).
- move: one planning step of planner.manipulation_step per 1/MANIP_RATE_HZ: eqs 170-172 from the object pose
  (MANIP_OBJ_FB 1) or the previous planning (0), the whole-body QP of eqs 173-176 and eq 177's contact wrench, which
  the vehicle hands to the allocation (eqs 25, 29; `external`), ramped in over WRENCH_RAMP_S. The end effector is
  asked at most MANIP_EE_SPEED along n_1, n_2 and e_z each, its height held at the contact's by integral action on
  the measured height; done when |e_r| < MANIP_DONE_ER for 1 s.
- reset: the end effector backs off by MANIP_STANDOFF along the normal (no more force), then done: hover.

Every motion of the end effector, the approach included, is planned by the same QP (joint range and speed, root
speed, static thrust and joint torque), so no phase commands a joint past its limits. The CoG target is the
forward kinematics of the planned configuration xi^des, the {CoG} attitude target R_root^des R_des^T; the joints
follow q^des.

Abort (hover in place, wrench dropped, STATUSTEXT with the reason): the stop command; the plate stops following
(contact lost: the measured end-effector ball more than MANIP_LOST_DIST from the plate's surface, or the plate that
far off its height at contact, for MANIP_LOST_S while moving it); the object's mocap pose stale (MANIP_OBJ_TMO); the sequence over MANIP_TMO; the mode leaving
HOVER (land, failsafe); an approach, contact or back-off point not reached in twice its straight-line time at
MANIP_APP_SPEED plus 10 s (a point the planner cannot reach: below the floor, past the joint range). A planning
QP that does not converge is not applied (counted in qp_failures).
"""
from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass

import numpy as np

from flightstack.link.api import CommandResult
from flightstack.link.statustext import SEVERITY_INFO, SEVERITY_WARNING
from flightstack.manipulation import feedback as fb
from flightstack.manipulation.approach import CONTACTS, PlateGeometry, plan_approach
from flightstack.manipulation.config import ManipulationConfig
from flightstack.manipulation.planner import ManipulationTask, manipulation_step
from flightstack.manipulation.whole_body import Configuration, WholeBodyModel, plan_step

IDLE, APPROACH, CONTACT, MOVE, RESET, DONE = range(6)
PHASE_NAMES = ("idle", "approach", "contact", "move", "reset", "done")
OBJECT_NAME = "plate"          # the scene object the motion capture reports (sim_bridge/scenes.py)
REACHED_M = 0.01               # planned end effector this close to its approach target ...
SETTLE_S = 1.0                 # ... and the phase this old: the next phase starts
SIDE_CLEARANCE = 0.008         # m, see _approach_plan
HEIGHT_GAIN = 0.2              # per planning step, see _height_correction
APPROACH_SPARE_S = 10.0        # s, see _step_approach
WRENCH_RAMP_S = 2.0            # s, see _step_move
HEIGHT_BAND = 0.02             # m, see _height_correction
DONE_HOLD_S = 1.0              # |e_r| < MANIP_DONE_ER this long: the move is done


@dataclass
class ObjectView:
    """The object as the motion capture sees it: planar pose (SE(2)), height of its centre, capture time."""
    r: np.ndarray
    psi: float
    z: float
    t: float


def object_view(objects: dict, name: str = OBJECT_NAME) -> ObjectView | None:
    pose = objects.get(name) if objects else None
    if pose is None:
        return None
    r, psi = fb.object_pose_from_mocap(pose.position, pose.quaternion)
    return ObjectView(r, psi, float(pose.position[2]), float(pose.t))


def distance_to_plate(p, obj: ObjectView, plate: PlateGeometry) -> float:
    """Euclidean distance from the point p (world) to the plate's box (centre obj.r, obj.z, yaw obj.psi)."""
    c, s = math.cos(obj.psi), math.sin(obj.psi)
    d = np.asarray(p, dtype=float) - np.array([obj.r[0], obj.r[1], obj.z])
    local = np.array([c * d[0] + s * d[1], -s * d[0] + c * d[1], d[2]])
    half = np.array([plate.width, plate.depth, plate.thickness]) * 0.5
    return float(np.linalg.norm(np.maximum(np.abs(local) - half, 0.0)))


def limited(v, max_norm: float) -> np.ndarray:
    """v scaled down to norm max_norm if longer."""
    v = np.asarray(v, dtype=float)
    n = float(np.linalg.norm(v))
    return v if n <= max_norm else v * (max_norm / n)


def percentile_us(samples: list[float], q: float) -> float:
    return float(np.percentile(samples, q) * 1e6) if samples else 0.0


class ManipulateSequence:
    """One per commander. `start`/`stop` answer the command; `step` runs every tick while active; `external` is
    the modelled contact wrench list for Controller.set_external_wrenches (a new list object when it changes)."""

    def __init__(self, commander):
        self.cmd = commander
        self.phase = IDLE
        self.external: list = []
        self.contact_lost = 0
        self.qp_failures = 0
        self.qp_s: list[float] = []
        self.goal = np.zeros(2)
        self.goal_yaw = 0.0
        self.feedback = True
        self.style = "side"
        self.obj: ObjectView | None = None
        self.ee_target = np.zeros(3)
        self.model_force = np.zeros(3)
        self.e_r = 0.0
        self.e_psi = 0.0
        self._wb: WholeBodyModel | None = None
        self._cfg: ManipulationConfig | None = None
        self._cfg_version = None
        self._xi: Configuration | None = None
        self._task: ManipulationTask | None = None
        self._plan = None
        self._next_plan = 0.0
        self._t0 = 0.0
        self._phase_t = 0.0
        self._lost_since: float | None = None
        self._done_since: float | None = None
        self._pct_n = 0
        self._phase_deadline: float | None = None   # approach, contact, reset: the target not reached by then aborts
        self._ref0 = np.zeros(3)                   # CoG reference segment of the current planning step
        self._ref_v: np.ndarray | None = None
        self._ref_t0 = self._ref_t1 = 0.0
        self._ee_s0 = self._obj_s0 = 0.0          # end effector and object along n_1 at contact
        self._obj_z0 = 0.0                         # object height at contact (its support's)
        self._pct = (0.0, 0.0)
        self._ceiling = np.inf                     # bottom contact: see MANIP_CEIL_GAP

    # ------------------------------------------------------------------ helpers
    @property
    def active(self) -> bool:
        return self.phase in (APPROACH, CONTACT, MOVE, RESET)

    @property
    def hold_z_integral(self) -> bool:
        """While pressing the plate from below the flight controller's z integral is held (the vehicle restores it
        after each tick): the ball is meant to be blocked by the plate, so the CoG's z error there is the contact's
        (and the joints' sag under it), not an unmodelled weight. Integrated, it would grow the modelled press of
        f_eta (eq 177, fed forward) without bound until the plate tips off its frames."""
        return self.phase == MOVE and self.style == "bottom"

    def _p(self, name: str) -> float:
        return float(self.cmd.registry.get(name))

    def _config(self) -> ManipulationConfig:
        reg = self.cmd.registry
        version = getattr(reg, "version", None)
        home = self.cmd.home
        z_min = (float(home[2]) + self._p("MANIP_ROOT_ZMIN")) if home is not None else -np.inf
        ceiling = self._ceiling
        if self._cfg is None or version is None or version != self._cfg_version or self._cfg.root_z_min != z_min \
                or self._cfg.ceiling != ceiling:
            cfg = ManipulationConfig.from_registry(reg, self.cmd.desc)
            # from below the ball carries f_eta of the plate's weight: less friction on its frames (eq 177)
            f_fric = (fb.unloaded_friction(cfg.f_fric, self._p("MANIP_OBJ_MASS"), self.cmd.desc.gravity, cfg.f_eta)
                      if self.style == "bottom" else cfg.f_fric)
            self._cfg = dataclasses.replace(cfg, root_z_min=z_min, ceiling=ceiling, f_fric=f_fric)
            self._cfg_version = version
        return self._cfg

    def _plate(self) -> PlateGeometry:
        return PlateGeometry(self._p("MANIP_PLATE_W"), self._p("MANIP_PLATE_D"), self._p("MANIP_PLATE_T"))

    def _measured_xi(self) -> Configuration:
        """xi from the measurement: R_root = R_{W,CoG} R_des ({CoG} = {L_1} R_des^T), r_root from the CoG."""
        inp, wb = self.cmd.inputs, self._wb
        q = np.asarray(inp.q_meas if inp.q_meas is not None else self.cmd.q_cmd, dtype=float)
        R_root = np.asarray(inp.cog_R) @ self.cmd.body_R
        m = wb._at(q)
        return Configuration.make(R_root, np.asarray(inp.cog_position) - R_root @ m.cog_root, q)

    def _fresh_object(self) -> ObjectView | None:
        obj = object_view(self.cmd.inputs.objects)
        if obj is None or self.cmd.inputs.now - obj.t > self._p("MANIP_OBJ_TMO"):
            return None
        return obj

    def _approach_plan(self, obj: ObjectView):
        z_top = obj.z + 0.5 * self._p("MANIP_PLATE_T")
        f_eta = self._p("MANIP_F_ETA") if self.style == "bottom" else 0.0
        radius = self._wb.ee.radius
        plan = plan_approach(obj.r, z_top, obj.psi, self.goal, self._plate(), radius, self.style,
                             standoff=self._p("MANIP_STANDOFF"), f_eta=f_eta,
                             edge_margin=self._p("MANIP_EDGE_MRG"))
        if self.style == "side":
            # the ball's lowest point stays SIDE_CLEARANCE above the plate's bottom face (its support surface: a
            # hatch flush with the floor), so it touches the edge without dragging on the floor
            z_min = z_top - self._p("MANIP_PLATE_T") + radius + SIDE_CLEARANCE
            dz = max(0.0, z_min - plan.contact[2])
            if dz > 0.0:
                lift = np.array([0.0, 0.0, dz])
                plan = dataclasses.replace(plan, contact=plan.contact + lift, pre_contact=plan.pre_contact + lift)
        return plan

    def _set_phase(self, phase: int, text: str | None = None, severity: int = SEVERITY_INFO) -> None:
        self.phase = phase
        self._phase_deadline = None
        self._phase_t = self.cmd.inputs.now
        self.cmd.events.append((self.cmd.inputs.now, f"MANIPULATE {PHASE_NAMES[phase]}"))
        if text:
            self.cmd._say(severity, text)

    def _set_external(self, wrenches: list) -> None:
        self.external = list(wrenches)
        self.model_force = (np.sum([np.asarray(w.force) for w in wrenches], axis=0) if wrenches
                            else np.zeros(3))

    # ------------------------------------------------------------------ commands
    def start(self, goal_xy, goal_yaw: float | None, contact: int) -> CommandResult:
        """MAV_CMD_DRAGON_MANIPULATE start: goal position (world ENU x, y), goal yaw (ENU; None = the object's
        present yaw), contact 0 side / 1 bottom. Refused with a reason, changing nothing, in the wrong state."""
        from flightstack.link.modes import FlightMode
        cmd = self.cmd
        if self.active:
            return CommandResult.rejected("Manipulate: already manipulating (stop first)")
        if cmd.mode != FlightMode.HOVER or not cmd.airborne:
            return CommandResult.denied(f"Manipulate: only while hovering (mode {cmd.mode.name})")
        if cmd._move is not None or cmd._transform is not None:
            return CommandResult.denied("Manipulate: a move is under way")
        if contact not in (0, 1):
            return CommandResult.denied(f"Manipulate: contact {contact} must be 0 (side) or 1 (bottom)")
        if not cmd.desc.end_effectors:
            return CommandResult.denied("Manipulate: the robot has no end effector")
        if cmd.inputs.q_meas is None:
            return CommandResult.denied("Manipulate: no joint measurement")
        obj = object_view(cmd.inputs.objects)
        if obj is None:
            return CommandResult.denied(f"Manipulate: no motion-capture pose of the object '{OBJECT_NAME}'")
        if cmd.inputs.now - obj.t > self._p("MANIP_OBJ_TMO"):
            return CommandResult.denied("Manipulate: the object's motion-capture pose is stale")
        goal = np.asarray(goal_xy, dtype=float)
        if goal.shape != (2,) or not np.all(np.isfinite(goal)):
            return CommandResult.denied("Manipulate: the goal position must be two finite numbers")
        yaw = obj.psi if goal_yaw is None else float(goal_yaw)
        if not math.isfinite(yaw):
            return CommandResult.denied("Manipulate: the goal yaw must be finite")
        if float(np.linalg.norm(goal - obj.r)) < 2.0 * self._p("MANIP_DONE_ER"):
            return CommandResult.denied("Manipulate: the object is already at its goal position")
        try:
            if self._wb is None:
                self._wb = WholeBodyModel(cmd.desc)
            self._config()
            prev = (self.goal, self.style)
            self.goal, self.style = goal.copy(), CONTACTS[contact]
            # from below, the body stays under the plate's frames (MANIP_CEIL_GAP under its bottom face)
            self._ceiling = (obj.z - 0.5 * self._p("MANIP_PLATE_T") - self._p("MANIP_CEIL_GAP")
                             if self.style == "bottom" else np.inf)
            try:
                self._plan = self._approach_plan(obj)
            except ValueError:
                self.goal, self.style = prev
                raise
        except ValueError as e:
            return CommandResult.denied(f"Manipulate: {e}")
        self.goal_yaw = fb.wrap_angle(yaw)
        self.feedback = self._p("MANIP_OBJ_FB") >= 0.5
        self.obj = obj
        self.contact_lost = 0
        self.qp_failures = 0
        self.qp_s = []
        self._task = None
        self._xi = self._measured_xi()
        self._t0 = self._next_plan = cmd.inputs.now
        self._lost_since = self._done_since = None
        self._set_external([])
        cmd._stop_move()
        self._set_phase(APPROACH, f"Manipulate: approach the {self.style} of the plate, goal "
                                  f"({goal[0]:.2f}, {goal[1]:.2f}) m yaw {self.goal_yaw:.2f} rad, object feedback "
                                  f"{'on' if self.feedback else 'off'}")
        return CommandResult.accepted()

    def stop(self) -> CommandResult:
        if not self.active:
            return CommandResult.denied("Manipulate: not manipulating")
        self.abort("stopped by command", SEVERITY_INFO)
        return CommandResult.accepted()

    def abort(self, why: str, severity: int = SEVERITY_WARNING) -> None:
        """Hover in place: the CoG target where the CoG is, level, the joints where the plan has them."""
        self._set_external([])
        self._ref_v = None
        self.cmd._hold_here()
        self._set_phase(IDLE, f"Manipulate: aborted, {why}; hovering", severity)

    # ------------------------------------------------------------------ per tick
    def step(self) -> None:
        from flightstack.link.modes import FlightMode
        cmd, inp = self.cmd, self.cmd.inputs
        if cmd.mode != FlightMode.HOVER:
            self._set_external([])
            self._set_phase(IDLE, f"Manipulate: aborted, mode {cmd.mode.name}", SEVERITY_WARNING)
            return
        obj = self._fresh_object()
        if obj is None:
            self.abort("the object's motion-capture pose is lost")
            return
        self.obj = obj
        if inp.now - self._t0 > self._p("MANIP_TMO"):
            self.abort(f"not done after {self._p('MANIP_TMO'):g} s")
            return
        if self.phase == MOVE and self._contact_lost(obj):
            return
        self._follow_reference()
        if inp.now + 1e-9 < self._next_plan:
            return
        cfg = self._config()
        self._next_plan += cfg.dt
        if self._next_plan < inp.now:            # never a burst of catch-up steps
            self._next_plan = inp.now + cfg.dt
        if self.phase in (APPROACH, CONTACT, RESET):
            self._step_approach(obj, cfg)
        elif self.phase == MOVE:
            self._step_move(obj, cfg)

    def _contact_lost(self, obj: ObjectView) -> bool:
        """The plate stops following: the measured end effector has gone MANIP_LOST_DIST further along n_1 than
        the plate since contact (it slid past or over it), or is that far from the plate's surface, or the plate's
        height has left its height at contact by that much (it fell off its support: onto the floor or the robot,
        where the ball may still touch it)."""
        inp = self.cmd.inputs
        ee = self._wb.ee_position(self._measured_xi())
        n1 = self._task.n1
        ahead = (float(ee @ n1) - self._ee_s0) - (float(obj.r @ n1[:2]) - self._obj_s0)
        dropped = abs(obj.z - self._obj_z0)
        gap = max(distance_to_plate(ee, obj, self._plate()) - self._wb.ee.radius, ahead, dropped)
        if gap <= self._p("MANIP_LOST_DIST"):
            self._lost_since = None
            return False
        if self._lost_since is None:
            self._lost_since = inp.now
        if inp.now - self._lost_since < self._p("MANIP_LOST_S"):
            return False
        self.contact_lost += 1
        why = (f"the plate left its support ({dropped:.2f} m off its height)" if dropped >= gap else
               f"the plate stopped following the end effector, {gap:.2f} m")
        self.abort(f"contact lost ({why})")
        return True

    def _follow_reference(self) -> None:
        if self._ref_v is None:
            return
        tg, now = self.cmd.targets, self.cmd.inputs.now
        if now >= self._ref_t1 - 1e-9:
            tg.position[:] = self._ref0 + self._ref_v * (self._ref_t1 - self._ref_t0)
            tg.velocity[:] = 0.0
            self._ref_v = None
            return
        tg.position[:] = self._ref0 + self._ref_v * (now - self._ref_t0)
        tg.velocity[:] = self._ref_v

    def _height_correction(self, z_des: float) -> np.ndarray:
        """Near and at contact the planned end-effector height is corrected by HEIGHT_GAIN of the measured
        height error each step (integral action on the flight controller's tracking error): a few mm decide
        between touching the plate's edge, dragging the ball on the floor and riding over the plate."""
        z = float(self._wb.ee_position(self._measured_xi())[2])
        z_plan = float(self._wb.ee_position(self._xi)[2])
        # anti-windup: the plan stays within HEIGHT_BAND of z_des (a ball resting on the floor or riding on the
        # plate must not drive the plan through them)
        z_new = min(max(z_plan + HEIGHT_GAIN * (z_des - z), z_des - HEIGHT_BAND), z_des + HEIGHT_BAND)
        return np.array([0.0, 0.0, z_new - z_plan])

    def _move_height(self) -> float:
        """The end effector's height target while moving: the contact's; from below, MANIP_LIFT above it (the ball
        lifts the plate's leading end off its frames: the press is then what carries that end, about half the
        plate's weight with the contact near the edge, sec. 5.3.2)."""
        z = float(self._plan.contact[2])
        return z + self._p("MANIP_LIFT") if self.style == "bottom" else z

    def _apply(self, xi: Configuration) -> bool:
        """xi^des to the flight controller's targets: CoG position by forward kinematics, {CoG} attitude, joints.
        A plan that would tilt the {CoG} frame beyond MANIP_TILT_MAX is not flown: the manipulation aborts (the
        whole-body QP bounds the root's rate, not its tilt; a three-link robot pushing the plate rolled itself
        past 1 rad, into the loss-of-control failsafe, as it stretched its short chain after the plate)."""
        cmd, wb = self.cmd, self._wb
        R_cog = xi.R_root @ cmd.body_R.T
        tilt = math.acos(max(-1.0, min(1.0, float(R_cog[2, 2]))))
        limit = self._p("MANIP_TILT_MAX")
        if limit > 0.0 and tilt > limit:
            self.abort(f"the plan would tilt the robot {tilt:.2f} rad, beyond MANIP_TILT_MAX {limit:g}")
            return False
        m = wb._at(xi.q)
        tg = cmd.targets
        # the CoG reference runs from where it is to the new target over one planning step, its velocity fed
        # forward (a step target and no feed-forward lag the CoG by v / K_p: centimetres at the end effector)
        p1 = xi.r_root + xi.R_root @ m.cog_root
        dt = self._config().dt
        self._ref0 = tg.position.copy()
        self._ref_v = (p1 - self._ref0) / dt
        self._ref_t0 = cmd.inputs.now
        self._ref_t1 = cmd.inputs.now + dt
        tg.velocity[:] = self._ref_v
        tg.acceleration[:] = 0.0
        tg.R[:] = R_cog
        cmd.yaw_target = math.atan2(tg.R[1, 0], tg.R[0, 0])
        cmd.q_cmd[:] = xi.q
        self._xi = xi
        return True

    def _timed(self, fn, *args, **kw):
        t0 = time.perf_counter()
        out = fn(*args, **kw)
        self.qp_s.append(time.perf_counter() - t0)
        return out

    def _step_approach(self, obj: ObjectView, cfg: ManipulationConfig) -> None:
        now = self.cmd.inputs.now
        if self.phase != RESET:
            self._plan = self._approach_plan(obj)
        target = self._plan.contact if self.phase == CONTACT else self._plan.pre_contact
        ee = self._wb.ee_position(self._xi)
        self.ee_target = target
        if self._phase_deadline is None:         # twice the straight-line time at MANIP_APP_SPEED, and 10 s
            self._phase_deadline = now + 2.0 * float(np.linalg.norm(target - ee)) / self._p("MANIP_APP_SPEED") \
                + APPROACH_SPARE_S
        elif now > self._phase_deadline:
            self.abort(f"the end effector cannot reach the {PHASE_NAMES[self.phase]} point "
                       f"({float(np.linalg.norm(target - ee)):.2f} m away)")
            return
        ask = limited(target - ee, self._p("MANIP_APP_SPEED") * cfg.dt)
        if self.phase == CONTACT:
            ask = ask + self._height_correction(target[2])
        step = self._timed(plan_step, self._wb, self._xi, ask, np.zeros(3), cfg)
        if not step.ok:
            self.qp_failures += 1
        elif not self._apply(step.xi):
            return
        reached = float(np.linalg.norm(target - self._wb.ee_position(self._xi))) < REACHED_M
        if not (reached and now - self._phase_t >= SETTLE_S):
            return
        if self.phase == APPROACH:
            self._set_phase(CONTACT, "Manipulate: closing in on the contact point")
        elif self.phase == CONTACT:
            self._task = ManipulationTask.from_approach(self._plan, obj.r, self.goal, self.goal_yaw)
            self._ee_s0 = float(self._wb.ee_position(self._measured_xi()) @ self._task.n1)
            self._obj_s0 = float(obj.r @ self._task.n1[:2])
            self._obj_z0 = obj.z
            self._set_phase(MOVE, "Manipulate: in contact, moving the plate")
        else:
            self._set_phase(DONE, f"Manipulate: done, object at ({obj.r[0]:.2f}, {obj.r[1]:.2f}) m yaw "
                                  f"{obj.psi:.3f} rad (QP p50 {percentile_us(self.qp_s, 50):.0f} us, p99 "
                                  f"{percentile_us(self.qp_s, 99):.0f} us)")
            self._ref_v = None
            self.cmd._hold_here()

    def _step_move(self, obj: ObjectView, cfg: ManipulationConfig) -> None:
        now = self.cmd.inputs.now
        task = self._task
        step = self._p("MANIP_EE_SPEED") * cfg.dt
        keep = self.style == "bottom"          # planner.limit_step: the grip carries the plate along n_2
        correction = self._height_correction(self._move_height())
        if self.feedback:
            out = self._timed(manipulation_step, self._wb, cfg, task, self._xi, obj.r, obj.psi, max_step=step,
                              correction=correction, keep_direction=keep)
        else:
            out = self._timed(manipulation_step, self._wb, cfg, task, self._xi, max_step=step,
                              correction=correction, keep_direction=keep)
        self.e_r, self.e_psi = out.e_r, out.e_psi
        self.ee_target = self._wb.ee_position(self._xi) + out.delta_r
        if not out.step.ok:
            self.qp_failures += 1
        elif not self._apply(out.xi):
            return
        # eq 177 ramps in over WRENCH_RAMP_S from the contact: fed forward at once, before the contact force has
        # built up, its moment about the CoG lifts the end effector off the edge
        ramp = min(1.0, (now - self._phase_t) / WRENCH_RAMP_S)
        w = out.external
        self._set_external([dataclasses.replace(w, force=tuple(ramp * f for f in w.force))])
        # done: the measured object at its goal along n_1 (without feedback the plan's belief; the paper's
        # previous planning stops where it thinks the object is)
        e_r = fb.position_error(self.goal, obj.r, task.n1) if self.feedback else out.e_r
        if abs(e_r) >= self._p("MANIP_DONE_ER"):
            self._done_since = None
            return
        if self._done_since is None:
            self._done_since = now
        if now - self._done_since < DONE_HOLD_S:
            return
        self._set_external([])
        # back off along the touched face's normal
        normal = self._plan.surface_normal
        self._plan = dataclasses.replace(self._plan, pre_contact=self._wb.ee_position(self._xi)
                                         + self._p("MANIP_STANDOFF") * normal)
        self._set_phase(RESET, f"Manipulate: goal reached (e_r {e_r:.3f} m, e_psi "
                               f"{fb.yaw_error(self.goal_yaw, obj.psi):.3f} rad), backing off")

    # ------------------------------------------------------------------ telemetry
    def fill_telemetry(self, tel) -> None:
        tel.manip_phase = self.phase
        if not self.active:                  # idle: the object as the motion capture sees it now
            self.obj = object_view(self.cmd.inputs.objects) or self.obj
        if self.obj is not None:
            tel.manip_object_position_enu = (float(self.obj.r[0]), float(self.obj.r[1]), float(self.obj.z))
            tel.manip_object_yaw = float(self.obj.psi)
        tel.manip_ee_target_enu = tuple(float(v) for v in self.ee_target)
        tel.manip_model_force_enu = tuple(float(v) for v in self.model_force)
        tel.manip_e_r = float(self.e_r)
        tel.manip_e_psi = float(self.e_psi)
        tel.manip_goal_enu = (float(self.goal[0]), float(self.goal[1]))
        tel.manip_goal_yaw = float(self.goal_yaw)
        if self._pct_n != len(self.qp_s):           # percentiles only when a solve was added
            self._pct_n = len(self.qp_s)
            self._pct = (percentile_us(self.qp_s, 50), percentile_us(self.qp_s, 99))
        tel.manip_qp_us_p50, tel.manip_qp_us_p99 = self._pct
        tel.manip_qp_failures = self.qp_failures
        tel.manip_contact_lost = self.contact_lost
        tel.manip_object_feedback = int(self.feedback)
        if self._wb is not None and self.cmd.inputs.q_meas is not None and self.phase != IDLE:
            tel.manip_ee_position_enu = tuple(float(v) for v in self._wb.ee_position(self._measured_xi()))
