"""Implicit task constraints (ITC) of LIBERO-Elegant: BDDL predicates and the per-step temporal monitor.

Five predicates are added to LIBERO's own predicate table, so extended BDDL goal files (see `bddl/`) parse
with LIBERO's parser and evaluate with `eval_predicate_fn` like `In` or `On`:

- `IsOnBottomOf(obj, holder)`  `obj` rests on `holder` only: touches it, and touches neither the robot nor
                               anything else (not leaning on a neighbour, not held, not on the table);
- `IsPreciselyOn(obj, target)` the centre of mass of `obj` lies within `PRECISE_PLACEMENT_TOLERANCE_M`
                               (horizontal) of the centre of `target` (a LIBERO region's centre, or an object's
                               centre of mass);
- `IsOrientationAligned(obj)`  `obj` is not tipped (its initial up direction within `TILT_TOLERANCE_DEG` of world
                               up) and, unless it looks the same turned (bowls, plates, cans), not turned about
                               the vertical by more than `TURN_TOLERANCE_DEG` (from its start, or from its target
                               compartment's axes where the task says so: the caddy's books); T-7's book must lie
                               flat: its thinnest side within the tilt tolerance of vertical, its long side along
                               either of the shelf's walls;
- `PositionUnchanged(obj)`     `obj` is within `NEIGHBOUR_DISPLACEMENT_TOLERANCE_M` of its start position;
- `IsInside(obj, region)`      LIBERO's `In`, judged on `obj`'s centre of mass instead of its body origin (used
                               where the origin sits below the region although the object rests inside: T-4).

The reference poses compare with the episode's start, which `ElegancyMonitor.reset` stores on the LIBERO env;
before that the comparing predicates are false.

Goals are point-in-time checks. `ElegancyMonitor` adds what only a trajectory can tell, every step: the
manipulated object is released only onto its holder and never falls faster than a short free fall (sampled at
every physics sub-step, grasped before or not), neighbours never move beyond the tolerance at any time and the
robot never touches them, a movable holder is not shoved; and it tells when every movable object of the scene has
come to rest (the moment task success may be judged). Each check belongs to one of the paper's four criteria;
every tolerance lives in `tolerances.py`.
"""

from __future__ import annotations

from collections import deque
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from lerobot_jiti.envs.libero_elegant import tolerances as tol
from lerobot_jiti.envs.libero_elegant.scene import (
    SubstepFallProbe,
    body_position,
    body_rotation,
    body_extents,
    centre_of_mass,
    contact_map,
    contacts_of,
    is_grasping,
    is_movable,
    model_of,
    rotation_angle_degrees,
    tilt_and_turn_degrees,
    touches,
    touches_robot,
)
from lerobot_jiti.envs.libero_elegant.tasks import ElegantTask, is_turn_symmetric

CRITERIA = ("task_sequence", "target_pose", "pose_alignment", "collision_free")
#: Which criterion each ITC goal predicate (lower-case, as LIBERO's parser stores it) verifies.
PREDICATE_CRITERION = {
    "isonbottomof": "target_pose",
    "ispreciselyon": "target_pose",
    "isorientationaligned": "pose_alignment",
    "positionunchanged": "collision_free",
}
REFERENCE_ATTRIBUTE = "_jiti_reference_poses"
TURN_TARGETS_ATTRIBUTE = "_jiti_turn_targets"  # object -> the region whose axes its turn is measured against
#: object that must end lying flat -> (its thinnest body axis, its longest body axis, the holder whose walls its
#: turn is measured against)
FLAT_RESTS_ATTRIBUTE = "_jiti_flat_rests"


@dataclass
class Violation:
    """One constraint violation: which check, when, and the measured value against its tolerance."""

    criterion: str
    check: str
    step: int
    value: float
    tolerance: float
    detail: str = ""
    #: what makes two violations of one check distinct (the neighbour's name, the predicate's arguments)
    key: str = field(default="", repr=False)

    def to_dict(self) -> dict:
        record = asdict(self)
        del record["key"]
        return record


# --- measurements against the episode's start ---------------------------------------------------------------
def _reference(env: Any, name: str) -> dict | None:
    """The start-of-episode pose of `name` stored by `ElegancyMonitor.reset` (None before any reset)."""
    reference = getattr(env, REFERENCE_ATTRIBUTE, None)
    return None if reference is None else reference.get(name)


def object_centre(env: Any, name: str) -> np.ndarray:
    """The centre (m, world) a placement of `name` is judged on: its centre of mass (see `scene.centre_of_mass`)."""
    return centre_of_mass(env, name)


def target_centre(object_state: Any) -> np.ndarray:
    """Centre of a placement target: a region's (site's) centre, or an object's centre of mass."""
    if object_state.object_state_type == "site":
        return np.array(object_state.get_geom_state()["pos"])
    return object_centre(object_state.env, object_state.object_name)


def tilt_and_turn(env: Any, name: str) -> tuple[float, float]:
    """(tilt, turn) in degrees (inf, inf without a reference). Tilt is since the start of the episode; so is the
    turn, unless the task measures it against its target region (`ElegantTask.turn_with_target`). An object
    that must end lying flat (`ElegantTask.lies_flat`): the tilt of its thinnest side from vertical and the turn
    of its long side from the holder's walls."""
    reference = _reference(env, name)
    if reference is None:
        return float("inf"), float("inf")
    flat = getattr(env, FLAT_RESTS_ATTRIBUTE, {}).get(name)
    if flat is not None:  # its thinnest side up (either face), its long side along either wall of the holder
        thin, long, holder = flat
        rotation = body_rotation(env, name)
        tilt = float(np.degrees(np.arccos(np.clip(abs(rotation[2, thin]), 0.0, 1.0))))
        return tilt, turn_from_axis(rotation[:, long], body_rotation(env, holder)[:, 0], period=90.0)
    tilt, turn = tilt_and_turn_degrees(reference["rotation"], body_rotation(env, name))
    region = getattr(env, TURN_TARGETS_ATTRIBUTE, {}).get(name)
    if region is not None:
        size = env.object_sites_dict[region].size
        square = abs(size[0] - size[1]) <= 0.05 * max(size[0], size[1])
        turn = turn_from_axis(body_rotation(env, name)[:, 0], np.array(env.sim.data.get_site_xmat(region))[:, 0],
                              period=90.0 if square else 180.0)
    return tilt, turn


def body_axes_by_extent(env: Any, name: str) -> tuple[int, int, int]:
    """The object's body axes (0-2) from its thinnest to its longest collision extent."""
    thinnest, middle, longest = (int(axis) for axis in np.argsort(body_extents(env, name)))
    return thinnest, middle, longest


def turn_from_axis(axis: np.ndarray, reference_axis: np.ndarray, period: float = 180.0) -> float:
    """Angle (deg) about the vertical between two axes' horizontal directions, folded by the target's symmetry:
    `period` 180 (a rectangular compartment: either way round, 0-90) or 90 (a square one: along either wall, 0-45)."""
    heading = np.degrees(np.arctan2(axis[1], axis[0]) - np.arctan2(reference_axis[1], reference_axis[0]))
    return float(abs((heading + period / 2.0) % period - period / 2.0))


def displacement(env: Any, name: str) -> float:
    """Distance (m) of the body from its start-of-episode position (inf without a reference)."""
    reference = _reference(env, name)
    if reference is None:
        return float("inf")
    return float(np.linalg.norm(body_position(env, name) - reference["pos"]))


def centre_offset(env: Any, name: str, target: str) -> float:
    """Horizontal distance (m) between the object's centre of mass and its target's centre."""
    states = env.object_states_dict
    return float(np.linalg.norm(object_centre(env, name)[:2] - target_centre(states[target])[:2]))


def orientation_error(env: Any, name: str) -> tuple[bool, float, float, str]:
    """(aligned, measured, tolerance, what) for IsOrientationAligned: the tilt, or the turn when only it fails."""
    tilt, turn = tilt_and_turn(env, name)
    if tilt > tol.TILT_TOLERANCE_DEG:
        return False, tilt, tol.TILT_TOLERANCE_DEG, f"tilted {tilt:.1f} deg (turned {turn:.1f} deg)"
    if not is_turn_symmetric(name) and turn > tol.TURN_TOLERANCE_DEG:
        return False, turn, tol.TURN_TOLERANCE_DEG, f"turned {turn:.1f} deg about the vertical (tilted {tilt:.1f})"
    return True, max(tilt, 0.0), tol.TILT_TOLERANCE_DEG, ""


# --- the BDDL predicates ----------------------------------------------------------------------------------
class IsOnBottomOf:
    def __call__(self, obj: Any, holder: Any) -> bool:
        env, name = obj.env, obj.object_name
        contacts = contacts_of(env, name)
        holder_geoms = set(model_of(env, holder.object_name).contact_geoms)
        own = set(model_of(env, name).contact_geoms)
        others = contacts - holder_geoms - own
        return bool(contacts & holder_geoms) and not others


class IsPreciselyOn:
    def __call__(self, obj: Any, target: Any) -> bool:
        return centre_offset(obj.env, obj.object_name, target.object_name) <= tol.PRECISE_PLACEMENT_TOLERANCE_M


class IsOrientationAligned:
    def __call__(self, obj: Any) -> bool:
        return orientation_error(obj.env, obj.object_name)[0]


class PositionUnchanged:
    def __call__(self, obj: Any) -> bool:
        return displacement(obj.env, obj.object_name) <= tol.NEIGHBOUR_DISPLACEMENT_TOLERANCE_M


class IsInside:
    """LIBERO's `In(obj, container)` with the object's centre of mass in place of its body origin."""

    def __call__(self, obj: Any, container: Any) -> bool:
        env = obj.env
        centre = object_centre(env, obj.object_name)
        if container.object_state_type == "site":
            name = container.object_name
            site = env.object_sites_dict[name]
            return bool(site.in_box(env.sim.data.get_site_xpos(name), env.sim.data.get_site_xmat(name), centre))
        holder = env.get_object(container.object_name)
        return bool(container.check_contact(obj) and holder.in_box(body_position(env, container.object_name), centre))


ITC_PREDICATES = {
    "isonbottomof": IsOnBottomOf(),
    "ispreciselyon": IsPreciselyOn(),
    "isorientationaligned": IsOrientationAligned(),
    "positionunchanged": PositionUnchanged(),
}
GOAL_PREDICATES = {"isinside": IsInside()}


def register_predicates() -> None:
    """Add the ITC and goal predicates to LIBERO's predicate table (idempotent; called by the env module)."""
    from libero.libero.envs.predicates import VALIDATE_PREDICATE_FN_DICT

    VALIDATE_PREDICATE_FN_DICT.update(ITC_PREDICATES)
    VALIDATE_PREDICATE_FN_DICT.update(GOAL_PREDICATES)


def measure_goal_predicate(env: Any, state: list[str]) -> tuple[float, float, str]:
    """The measured value, tolerance and a short account behind a failed ITC goal predicate."""
    name, args = state[0], state[1:]
    if name == "ispreciselyon":
        offset = centre_offset(env, *args)
        return offset, tol.PRECISE_PLACEMENT_TOLERANCE_M, f"{' '.join(args)}: centre {offset * 100:.1f} cm off"
    if name == "isorientationaligned":
        _, value, limit, what = orientation_error(env, args[0])
        return value, limit, f"{args[0]} {what}"
    if name == "positionunchanged":
        moved = displacement(env, args[0])
        return moved, tol.NEIGHBOUR_DISPLACEMENT_TOLERANCE_M, f"{args[0]} moved {moved * 100:.1f} cm"
    touching = sorted({geom.rsplit("_g", 1)[0] for geom in contacts_of(env, args[0])})
    return 0.0, 0.0, f"{' '.join(args)}: touches {', '.join(touching) or 'nothing'}"


# --- the temporal monitor ----------------------------------------------------------------------------------
class ElegancyMonitor:
    """Watches one episode of a LIBERO-Elegant task: records constraint violations and tells when it settled.

    Args:
        task: the task (its manipulated object, holder and neighbours). A movable holder (basket, tray, plate)
            must not be shoved; a fixture holder (stove, caddy, shelf) cannot move. Pushing tasks have no holder:
            the release check is skipped, the drop check still runs.
    """

    def __init__(self, task: ElegantTask):
        self.manipulated = task.manipulated
        self.holder = task.holder
        self.neighbours = task.neighbours
        self._target, self._turn_with_target = task.target, task.turn_with_target
        self._lies_flat = task.lies_flat
        self.fall_probe = SubstepFallProbe()
        self._movable: list[str] = []
        self._holder_movable = False
        self._clear()

    def _clear(self) -> None:
        """Forget the episode's record: violations, release, rest window and step counters."""
        self.violations: list[Violation] = []
        self.release_step: int | None = None
        self._was_grasped = False
        self._ungrasped_steps = 0
        self._free_steps = 0
        self._touched_holder = False  # whether the object touched its holder since it was last free of the robot
        self._released_checked = False
        self._window: deque[tuple[np.ndarray, np.ndarray]] = deque(maxlen=tol.SETTLE_WINDOW_STEPS + 1)
        self._at_rest = False
        self._step = 0

    def reset(self, env: Any, constraints: bool = True) -> None:
        """Store the start poses (on the env, for the predicates), attach the sub-step fall probe (unless
        `constraints` is False: then only rest is tracked), and clear the record."""
        self._movable = [name for name in env.objects_dict if is_movable(env, name)]
        model = env.sim.model._model
        self._body_ids = np.array([env.obj_body_id[name] for name in self._movable])
        dofs = [int(model.joint(model_of(env, name).joints[0]).dofadr[0]) for name in self._movable]
        self._linear_dofs = np.array([[d, d + 1, d + 2] for d in dofs])
        self._angular_dofs = self._linear_dofs + 3
        self._holder_movable = self.holder is not None and is_movable(env, self.holder)
        reference = {name: {"pos": body_position(env, name), "rotation": body_rotation(env, name)}
                     for name in self._movable}
        setattr(env, REFERENCE_ATTRIBUTE, reference)
        setattr(env, TURN_TARGETS_ATTRIBUTE, {self.manipulated: self._target} if self._turn_with_target else {})
        setattr(env, FLAT_RESTS_ATTRIBUTE, {self.manipulated: (*body_axes_by_extent(env, self.manipulated)[::2],
                                                                self.holder)} if self._lies_flat else {})
        if constraints:
            self.fall_probe.attach(env, self.manipulated)
        self._clear()

    def _flag(self, criterion: str, check: str, value: float, tolerance: float, detail: str = "",
              key: str | None = None) -> None:
        """Record a violation at the first step its (check, key) occurs (key defaults to the detail); later
        occurrences only raise its value to the worst seen (a fall keeps accelerating after it passed the limit)."""
        key = detail if key is None else key
        for violation in self.violations:
            if violation.check == check and violation.key == key:
                if value > violation.value:
                    violation.value, violation.detail = float(value), detail
                return
        self.violations.append(Violation(criterion, check, self._step, float(value), float(tolerance), detail, key))

    def update(self, env: Any, constraints: bool = True) -> None:
        """Track grasp and rest after one environment step, and check the temporal constraints.

        With `constraints=False` only what task success needs (released, scene at rest) is tracked.
        """
        self._step += 1
        everything = contact_map(env)
        contacts = contacts_of(env, self.manipulated, everything)
        on_robot = touches_robot(contacts)
        grasped = is_grasping(env, self.manipulated, everything)
        fastest_fall = self.fall_probe.take()
        self._track_rest(env, held=on_robot)  # a grasp is finger contact, so it is robot contact too
        if not constraints:
            return
        if grasped:
            self._was_grasped, self._ungrasped_steps, self._free_steps, self._released_checked = True, 0, 0, False
            self._touched_holder = False
        elif self._was_grasped:
            self._ungrasped_steps += 1
            if self._ungrasped_steps == 1:
                self.release_step = self._step  # the key moment of a pick-and-place (last release wins)
            # free: no robot part touches it any more (an object sliding down an opening finger is not let go yet);
            # it must touch the holder at some step of the window (resting there, contact can drop out for a step
            # when the hand nudges it: T-7's book pushed along the shelf)
            if on_robot:
                self._free_steps, self._touched_holder = 0, False
            else:
                self._free_steps += 1
                self._touched_holder = self._touched_holder or (
                    self.holder is not None and touches(env, self.manipulated, self.holder, everything))
            if self._free_steps == tol.RELEASE_CONFIRM_STEPS and not self._released_checked:
                self._released_checked = True
                if self.holder is not None and not self._touched_holder:
                    height = float(body_position(env, self.manipulated)[2] - body_position(env, self.holder)[2])
                    self._flag("task_sequence", "premature_release", height, 0.0, "released away from the holder")
        if not on_robot and fastest_fall > tol.DROP_SPEED_TOLERANCE_MPS:
            height_cm = fastest_fall**2 / (2.0 * tol.GRAVITY_MPS2) * 100.0
            self._flag("task_sequence", "drop", fastest_fall, tol.DROP_SPEED_TOLERANCE_MPS,
                       f"hit at {fastest_fall:.2f} m/s (a {height_cm:.1f} cm free fall)", key="")
        for name in self.neighbours:
            moved = displacement(env, name)
            if moved > tol.NEIGHBOUR_DISPLACEMENT_TOLERANCE_M:
                self._flag("collision_free", "neighbour_displaced", moved, tol.NEIGHBOUR_DISPLACEMENT_TOLERANCE_M, name)
            if touches_robot(contacts_of(env, name, everything)):
                self._flag("collision_free", "robot_contact", 1.0, 0.0, name)
        if self._holder_movable:
            moved = displacement(env, self.holder)
            if moved > tol.HOLDER_DISPLACEMENT_TOLERANCE_M:
                self._flag("collision_free", "holder_displaced", moved, tol.HOLDER_DISPLACEMENT_TOLERANCE_M, self.holder)

    def _track_rest(self, env: Any, held: bool) -> None:
        """At rest: the manipulated object is free of the robot, and over the last `SETTLE_WINDOW_STEPS` every
        movable object moved and turned less than the settle drifts, and moves slower than the settle speeds now."""
        data = env.sim.data._data
        poses = (data.xpos[self._body_ids].copy(), data.xquat[self._body_ids].copy())
        self._window.append(poses)
        if held or len(self._window) < self._window.maxlen:
            self._at_rest = False
            return
        oldest_pos, oldest_quat = self._window[0]
        drift = np.linalg.norm(poses[0] - oldest_pos, axis=1).max()
        rotation = rotation_angle_degrees(poses[1], oldest_quat).max()
        speed = np.linalg.norm(data.qvel[self._linear_dofs], axis=1).max()
        spin = np.degrees(np.linalg.norm(data.qvel[self._angular_dofs], axis=1).max())
        self._at_rest = bool(drift <= tol.SETTLE_DRIFT_M and rotation <= tol.SETTLE_ROTATION_DEG
                             and speed < tol.SETTLE_SPEED_MPS and spin < tol.SETTLE_ANGULAR_SPEED_DPS)

    @property
    def holder_is_watched(self) -> bool:
        """Whether the holder is checked for displacement (a movable one, after `reset`)."""
        return self._holder_movable

    @property
    def settled(self) -> bool:
        """The manipulated object is free of the robot and every movable object has been still for the window."""
        return self._at_rest

    def goal_failures(self, env: Any, goal_states: list[list[str]]) -> list[Violation]:
        """The extended goal's ITC predicates that fail now, with their measurements (not recorded)."""
        failures = []
        for state in goal_states:
            name = state[0]
            if name in PREDICATE_CRITERION and not env._eval_predicate(state):
                value, tolerance, detail = measure_goal_predicate(env, state)
                failures.append(Violation(PREDICATE_CRITERION[name], name, self._step, value, tolerance, detail,
                                          " ".join(state[1:])))
        return failures

    def record(self, failures: list[Violation]) -> None:
        """Record the goal predicates that failed when the episode was judged."""
        for violation in failures:
            self._flag(violation.criterion, violation.check, violation.value, violation.tolerance, violation.detail,
                       violation.key)

    def criteria(self) -> dict[str, bool]:
        """True for every criterion without a violation so far."""
        violated = {v.criterion for v in self.violations}
        return {criterion: criterion not in violated for criterion in CRITERIA}
