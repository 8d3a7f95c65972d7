"""Implicit task constraints (ITC) of LIBERO-Elegant: BDDL predicates and per-step temporal monitors.

Five predicates are added to LIBERO's own predicate table, so extended BDDL goal files (see `bddl/`) parse
with LIBERO's parser and evaluate with `eval_predicate_fn` like `In` or `On`:

- `IsGrasping(obj)`            the robot's gripper holds `obj`;
- `IsOnBottomOf(obj, holder)`  `obj` rests on `holder` only: touches it, and touches neither the robot nor
                               anything else (not leaning on a neighbour, not held, not on the table);
- `IsPreciselyOn(obj, target)` `obj`'s centre lies within `PRECISE_PLACEMENT_TOLERANCE_M` (horizontal) of the
                               centre of `target` (an object or a LIBERO region);
- `IsOrientationAligned(obj)`  `obj`'s body z axis deviates at most `ORIENTATION_TOLERANCE_DEG` from its
                               direction at the start of the episode (not tipped over, not turned: for
                               LIBERO's bottles and boxes that axis is horizontal, so turning counts);
- `PositionUnchanged(obj)`     `obj` is within `NEIGHBOUR_DISPLACEMENT_TOLERANCE_M` of its start position.

The last two compare with the episode's start poses, which `ElegancyMonitor.reset` stores on the LIBERO env;
before that they are false.

Goals are point-in-time checks. `ElegancyMonitor` adds what only a trajectory can tell, every step:
the manipulated object is released only onto its holder, never dropped (downward speed above
`DROP_SPEED_TOLERANCE_MPS` while not held), neighbours never move more than the tolerance at any time and
the robot never touches them. Each check belongs to one of the paper's four criteria.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

# --- tolerances (named, documented constants) ------------------------------------------------------------
#: Horizontal distance (m) between an object's centre and its target's centre for IsPreciselyOn.
PRECISE_PLACEMENT_TOLERANCE_M = 0.03
#: Angle (degrees) between an object's body z axis and its initial direction for IsOrientationAligned.
ORIENTATION_TOLERANCE_DEG = 20.0
#: Displacement (m) of a neighbour object from its initial position for PositionUnchanged.
NEIGHBOUR_DISPLACEMENT_TOLERANCE_M = 0.02
#: Downward speed (m/s) of the released object counted as a drop (a free fall of about 3 cm).
DROP_SPEED_TOLERANCE_MPS = 0.8
#: Consecutive steps without grasp before a release is judged (grasp detection flickers while carrying).
RELEASE_CONFIRM_STEPS = 3
#: Speed (m/s) below which the manipulated object counts as at rest, and for how many steps in a row the
#: scene must be at rest (and the object released) before task success counts.
SETTLE_SPEED_MPS = 0.02
SETTLE_STEPS = 5

CRITERIA = ("task_sequence", "target_pose", "pose_alignment", "collision_free")
#: Which criterion each goal predicate (lower-case, as LIBERO's parser stores it) verifies.
PREDICATE_CRITERION = {
    "isonbottomof": "target_pose",
    "ispreciselyon": "target_pose",
    "isorientationaligned": "pose_alignment",
    "positionunchanged": "collision_free",
    "isgrasping": "task_sequence",
}
ROBOT_GEOM_PREFIXES = ("robot0_", "gripper0_")
FINGER_GEOMS = ("gripper0_finger1", "gripper0_finger2")
REFERENCE_ATTRIBUTE = "_jiti_reference_poses"


@dataclass
class Violation:
    """One constraint violation: which check, when, and the measured value against its tolerance."""

    criterion: str
    check: str
    step: int
    value: float
    tolerance: float
    detail: str = ""

    def to_dict(self) -> dict:
        return asdict(self)


# --- scene queries on a LIBERO (robosuite) environment ------------------------------------------------------
def body_position(env: Any, name: str) -> np.ndarray:
    return np.array(env.sim.data.body_xpos[env.obj_body_id[name]])


def body_up_axis(env: Any, name: str) -> np.ndarray:
    """The body's local z axis in world coordinates."""
    return np.array(env.sim.data.body_xmat[env.obj_body_id[name]]).reshape(3, 3)[:, 2]


def body_velocity(env: Any, name: str) -> np.ndarray:
    model = _model(env, name)
    return np.array(env.sim.data.get_body_xvelp(model.root_body))


def _model(env: Any, name: str) -> Any:
    if name in env.objects_dict:
        return env.objects_dict[name]
    return env.fixtures_dict[name]


def contact_map(env: Any) -> dict[str, set[str]]:
    """Every named geom in contact -> the named geoms it touches, from one pass over MuJoCo's contacts."""
    names = getattr(env, "_jiti_geom_names", None)
    if names is None:
        model = env.sim.model
        names = [model.geom_id2name(i) for i in range(model.ngeom)]
        env._jiti_geom_names = names
    data = env.sim.data
    touching: dict[str, set[str]] = {}
    for contact in data.contact[: data.ncon]:
        first, second = names[contact.geom1], names[contact.geom2]
        if first and second:
            touching.setdefault(first, set()).add(second)
            touching.setdefault(second, set()).add(first)
    return touching


def contacts_of(env: Any, name: str, contacts: dict[str, set[str]] | None = None) -> set[str]:
    """Names of the (named) geoms touching the object `name` (pass `contact_map(env)` to reuse one pass)."""
    contacts = contact_map(env) if contacts is None else contacts
    own = _model(env, name).contact_geoms
    return set().union(*(contacts.get(geom, ()) for geom in own)) - set(own)


def touches(env: Any, name: str, other: str, contacts: dict[str, set[str]] | None = None) -> bool:
    return bool(contacts_of(env, name, contacts) & set(_model(env, other).contact_geoms))


def touches_robot(contacts: set[str]) -> bool:
    return any(geom.startswith(ROBOT_GEOM_PREFIXES) for geom in contacts)


def is_grasping(env: Any, name: str, contacts: dict[str, set[str]] | None = None) -> bool:
    """Both fingers of the robot's gripper touch the object (robosuite's `_check_grasp` only looks at the
    finger pads, which LIBERO's objects are often held without)."""
    contacts = contacts_of(env, name, contacts)
    return any(FINGER_GEOMS[0] in g for g in contacts) and any(FINGER_GEOMS[1] in g for g in contacts)


def target_centre(object_state: Any) -> np.ndarray:
    return np.array(object_state.get_geom_state()["pos"])


def _reference(env: Any, name: str) -> dict | None:
    """The start-of-episode pose of `name` stored by `ElegancyMonitor.reset` (None before any reset)."""
    reference = getattr(env, REFERENCE_ATTRIBUTE, None)
    return None if reference is None else reference.get(name)


def tilt_degrees(env: Any, name: str) -> float:
    """Angle between the body's up axis now and at the start of the episode (inf without a reference)."""
    reference = _reference(env, name)
    if reference is None:
        return float("inf")
    cosine = float(np.clip(np.dot(body_up_axis(env, name), reference["up"]), -1.0, 1.0))
    return float(np.degrees(np.arccos(cosine)))


def displacement(env: Any, name: str) -> float:
    """Distance of the body from its start-of-episode position (inf without a reference)."""
    reference = _reference(env, name)
    if reference is None:
        return float("inf")
    return float(np.linalg.norm(body_position(env, name) - reference["pos"]))


# --- the BDDL predicates ----------------------------------------------------------------------------------
class IsGrasping:
    def __call__(self, obj: Any) -> bool:
        return is_grasping(obj.env, obj.object_name)


class IsOnBottomOf:
    def __call__(self, obj: Any, holder: Any) -> bool:
        env, name = obj.env, obj.object_name
        contacts = contacts_of(env, name)
        holder_geoms = set(_model(env, holder.object_name).contact_geoms)
        own = set(_model(env, name).contact_geoms)
        others = contacts - holder_geoms - own
        return bool(contacts & holder_geoms) and not others


class IsPreciselyOn:
    def __call__(self, obj: Any, target: Any) -> bool:
        offset = target_centre(obj)[:2] - target_centre(target)[:2]
        return float(np.linalg.norm(offset)) <= PRECISE_PLACEMENT_TOLERANCE_M


class IsOrientationAligned:
    def __call__(self, obj: Any) -> bool:
        return tilt_degrees(obj.env, obj.object_name) <= ORIENTATION_TOLERANCE_DEG


class PositionUnchanged:
    def __call__(self, obj: Any) -> bool:
        return displacement(obj.env, obj.object_name) <= NEIGHBOUR_DISPLACEMENT_TOLERANCE_M


ITC_PREDICATES = {
    "isgrasping": IsGrasping(),
    "isonbottomof": IsOnBottomOf(),
    "ispreciselyon": IsPreciselyOn(),
    "isorientationaligned": IsOrientationAligned(),
    "positionunchanged": PositionUnchanged(),
}


def register_predicates() -> None:
    """Add the ITC predicates to LIBERO's predicate table (idempotent; called by the env module)."""
    from libero.libero.envs.predicates import VALIDATE_PREDICATE_FN_DICT

    VALIDATE_PREDICATE_FN_DICT.update(ITC_PREDICATES)


# --- the temporal monitor ----------------------------------------------------------------------------------
class ElegancyMonitor:
    """Watches one episode of a LIBERO-Elegant task and records constraint violations.

    Args:
        manipulated: the object the task moves.
        holder: the object it must be released onto (container, plate, stove), or None for tasks without a
            pick (pushing): then the release check is skipped.
        neighbours: the other movable objects, which must not be displaced or touched.
    """

    def __init__(self, manipulated: str, holder: str | None, neighbours: tuple[str, ...]):
        self.manipulated = manipulated
        self.holder = holder
        self.neighbours = neighbours
        self._clear()

    def _clear(self) -> None:
        """Forget the episode's record: violations, release, rest and step counters."""
        self.violations: list[Violation] = []
        self.release_step: int | None = None
        self._was_grasped = False
        self._ungrasped_steps = 0
        self._released_checked = False
        self._rest_steps = 0
        self._step = 0

    def reset(self, env: Any) -> None:
        """Store the reference poses (on the env, for the predicates) and clear the episode's record."""
        reference = {
            name: {"pos": body_position(env, name), "up": body_up_axis(env, name)}
            for name in (self.manipulated, *self.neighbours)
        }
        setattr(env, REFERENCE_ATTRIBUTE, reference)
        self._clear()

    def _flag(self, criterion: str, check: str, value: float, tolerance: float, detail: str = "") -> None:
        if not any(v.check == check and v.detail == detail for v in self.violations):  # first occurrence only
            self.violations.append(Violation(criterion, check, self._step, float(value), float(tolerance), detail))

    def update(self, env: Any, constraints: bool = True) -> None:
        """Track grasp and rest after one environment step, and check the temporal constraints.

        With `constraints=False` only what task success needs (released, at rest) is tracked.
        """
        self._step += 1
        everything = contact_map(env)
        contacts = contacts_of(env, self.manipulated, everything)
        grasped = is_grasping(env, self.manipulated, everything)
        velocity = body_velocity(env, self.manipulated)
        at_rest = not grasped and not touches_robot(contacts) and np.linalg.norm(velocity) < SETTLE_SPEED_MPS
        self._rest_steps = self._rest_steps + 1 if at_rest else 0
        if not constraints:
            return
        if grasped:
            self._was_grasped, self._ungrasped_steps, self._released_checked = True, 0, False
        elif self._was_grasped:
            self._ungrasped_steps += 1
            if self._ungrasped_steps == 1:
                self.release_step = self._step  # the key moment of a pick-and-place (last release wins)
            if self._ungrasped_steps == RELEASE_CONFIRM_STEPS and not self._released_checked:
                self._released_checked = True
                if self.holder is not None and not touches(env, self.manipulated, self.holder, everything):
                    height = float(body_position(env, self.manipulated)[2] - body_position(env, self.holder)[2])
                    self._flag("task_sequence", "premature_release", height, 0.0, "released away from the holder")
            if not touches_robot(contacts) and -velocity[2] > DROP_SPEED_TOLERANCE_MPS:
                self._flag("task_sequence", "drop", -velocity[2], DROP_SPEED_TOLERANCE_MPS)
        for name in self.neighbours:
            moved = displacement(env, name)
            if moved > NEIGHBOUR_DISPLACEMENT_TOLERANCE_M:
                self._flag("collision_free", "neighbour_displaced", moved, NEIGHBOUR_DISPLACEMENT_TOLERANCE_M, name)
            if touches_robot(contacts_of(env, name, everything)):
                self._flag("collision_free", "robot_contact", 1.0, 0.0, name)

    @property
    def settled(self) -> bool:
        """The manipulated object is released and at rest for `SETTLE_STEPS` steps."""
        return self._rest_steps >= SETTLE_STEPS

    def check_goal_constraints(self, env: Any, goal_states: list[list[str]]) -> None:
        """Evaluate the extended goal's ITC predicates now (at success) and record the ones that fail."""
        for state in goal_states:
            name = state[0]
            if name not in PREDICATE_CRITERION or name == "isgrasping":
                continue
            if not env._eval_predicate(state):
                value, tolerance = _measure(env, state)
                self._flag(PREDICATE_CRITERION[name], name, value, tolerance, " ".join(state[1:]))

    def criteria(self) -> dict[str, bool]:
        """True for every criterion without a violation so far."""
        violated = {v.criterion for v in self.violations}
        return {criterion: criterion not in violated for criterion in CRITERIA}


def _measure(env: Any, state: list[str]) -> tuple[float, float]:
    """The measured value and tolerance behind a failed goal predicate (for the violation details)."""
    name, args = state[0], state[1:]
    if name == "ispreciselyon":
        obj, target = (env.object_states_dict[a] for a in args)
        return float(np.linalg.norm(target_centre(obj)[:2] - target_centre(target)[:2])), PRECISE_PLACEMENT_TOLERANCE_M
    if name == "isorientationaligned":
        return tilt_degrees(env, args[0]), ORIENTATION_TOLERANCE_DEG
    if name == "positionunchanged":
        return displacement(env, args[0]), NEIGHBOUR_DISPLACEMENT_TOLERANCE_M
    return 0.0, 0.0
