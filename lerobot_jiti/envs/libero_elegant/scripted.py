"""The scripted demonstrator of LIBERO-Elegant: OSC way-points from the simulator's poses, for every task.

A task's goal decides its skills: a `Turnon` goal first turns the appliance's knob (`TurnKnob`); a task with a
holder is a pick-and-place (`PickAndPlace`); one without is a push (`Push`). What differs between objects is
where they are taken, read from their geometry: across the narrow side of a box or book (top grasp), by the
rim (a bowl wider than the open hand), by the handle (the frying pan). Heights come from the scene (the tables
stand at 0.44-0.90 m), the placement from the object's centre of mass as it hangs in the hand, and the object's
heading is steered while carrying (kept from its start, or turned to fit the caddy's compartments).

Each quality style breaks one implicit constraint, so the monitors can be checked against ground truth and
mixed-quality datasets collected:

    elegant            every constraint kept
    premature_release  opens high above the holder: the object drops (task sequence)
    off_centre         places / pushes it `OFF_CENTRE_M` from the target's centre, still on it, or leaves it short of
                       the centre (T-7: not pushed all the way in) (target pose)
    misaligned         sets it down turned `MISALIGN_TURN_DEG` about the vertical, the way round farther from
                       the neighbours (pose alignment)
    collision          carries it down beside a neighbour and low through it, or first sweeps the empty hand
                       into one from beside it (pushing, and taking an edge-held book) (collision-free)

`styles_for` says which styles a task can show (with the physical reason where one is left out).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from lerobot_jiti.envs.libero_elegant.constraints import displacement, object_centre, target_centre, tilt_and_turn
from lerobot_jiti.envs.libero_elegant.scene import (
    FINGER_GEOMS,
    body_extents,
    body_rotation,
    collision_points,
    contact_map,
    contacts_of,
    geom_corners,
    geom_points,
    is_grasping,
    model_of,
    touches,
    touches_robot,
)
from lerobot_jiti.envs.libero_elegant.tasks import ElegantTask, is_turn_symmetric

STYLES = ("elegant", "premature_release", "off_centre", "misaligned", "collision")
#: Styles a task cannot show while still completing it, and why (checked by `styles_for`).
UNSHOWABLE_STYLES: dict[str, dict[str, str]] = {
    "T-0": {"off_centre": "set 4.5 cm off the basket's centre the 14.6 cm tall ketchup lands on the basket's sloped "
                          "side and tips (5 of 6 init states; along the other axis the hand shoves the basket)"},
    "T-2": {"off_centre": "LIBERO's own On(bowl, plate) allows only 3 cm, the precision tolerance itself"},
    "T-4": {"off_centre": "the 5.6 x 12.4 cm back compartment holds the 10 cm wide book within 1.2 cm of its centre",
            "misaligned": "a book turned 30 deg or more does not enter the 5.6 cm wide back compartment"},
    "T-5": {"off_centre": "the 12.4 cm square compartment holds the 10 cm wide book within 1.2 cm of its centre "
                          "across its width, and along its thickness the finger outside it meets the wall"},
    "T-7": {"premature_release": "the compartment is as high as the book: let go tilted with its far end on the floor "
                                 "it falls flat slower than a 3 cm fall, let go 1-2 cm higher it wedges at 40 deg "
                                 "between floor and ceiling (the task fails)",
            "misaligned": "the book is slid in lengthwise by the hand behind it and laid down by pivoting about its "
                          "far end; turned 30 deg it is 17.5 cm deep in the 18 cm deep compartment, and nothing steers "
                          "it once it lies there"},
    "T-6": {"premature_release": "pushing: nothing is grasped or released",
            "misaligned": "the plate looks the same turned (only its tilt counts) and a push does not tip it"},
}
OFF_CENTRE_M = 0.045  # placement offset of the off_centre style (tolerance 3 cm)
PUSH_OFF_CENTRE_M = 0.04  # short push of the off_centre style: its goal this far from the region's centre along
                          # the diagonal toward the push's start (T-6's region allows 4 cm along each axis, 5.7
                          # along its diagonals; the tolerance is 3 cm; the plate stops 0.1-1 cm past the goal)
PUSH_CLEARANCE_M = 0.025  # a pushed object passes neighbours this far apart (edge to edge)
PUSH_STEP_M = 0.02  # the push aims the hand this far ahead of where it is (~0.2 cm per step)
PUSH_LOST_M = 0.02  # the hand this far from the object's centre has lost it (it slipped back): press afresh
PUSH_RELIFT_M = 0.012  # ... lifting this far to move back over it (the object is left alone for ~10 steps)
PUSH_HEIGHT_M = 0.013  # hand height above the pushed object's bottom: fingertips pressing lightly on its floor
PUSH_DRAG_M = 0.02  # the drag moves the object at least this far, and on until the open hand fits behind it
PUSH_STRADDLE_HEIGHT_M = 0.019  # straddling: grip point above the object's bottom (fingertips 6 mm up: the front
                                # one on the floor, 8.6 mm up, the rear one against the lip, 13-19 mm up)
PUSH_LIP_GAP_M = 0.003  # straddling: the rear finger's inner face comes down this far behind the object's rim
PUSH_STRADDLE_LIFT_M = 0.03  # ... comes down onto it from this far above (the fingertips then 1.2 cm over the lip)
PUSH_STRADDLE_TURN_SPEED = 0.3  # ... turning at most ~1 deg a step (turned fast, the open fingers fling the plate)
#: ... taking up the straddle (after the drag, on a new leg, or with the rear finger over the lip) it aims this
#: many times its error ahead: approached at the plain gain, the plate was left untouched for 14-20 steps and
#: judged at rest where it stood (the settle window is 10 steps), in the region before the push was done
PUSH_STRADDLE_BRISK = 2.5
PUSH_STRADDLE_YAW_RAD = np.radians(8.0)  # ... descending once turned along the push within this (finishing the turn
                                         # on the way down: above the plate the hand has let go of it, and ~20 steps
                                         # let go the env judges the push done)
PUSH_OVER_LIP_M = 0.035  # ... and has gone over the lip once the hand is this far ahead of where it should be
OPEN_FINGER_INNER_M, OPEN_FINGER_OUTER_M = 0.032, 0.068  # open hand: each finger's inner and outer face from the
FINGER_HALF_WIDTH_M = 0.013                               # grip point along the closing line; half its width
PUSH_STEER_WINDOW = 4  # straddling, the push is steered from the object's motion over this many steps
PUSH_STEER_MIN_MOVE_M = 0.003  # ... once it moved this far over them
PUSH_STEER_GAIN = 0.3  # ... turning the push by this fraction of the object's veer each step
PUSH_STEER_MAX = np.radians(45.0)  # ... by at most this much
PUSH_VIA_M = 0.02  # a via point counts as reached within this
PUSH_DONE_M = 0.01  # the push ends with the object's centre this close to its goal, or once it has run past it
PUSH_MIN_STEP_M = 0.01  # ... slowing down to no shorter a step than this (less does not overcome the friction)
MISALIGN_TURN_DEG = 65.0  # the misaligned style's turn (tolerance 30 deg; set down, T-0's ketchup pivots back ~20)
MISALIGN_COMPARTMENT_TURN_DEG = 50.0  # ... into a caddy compartment (T-5's square one folds it to -40)
SWEEP_DISPLACEMENT_M = 0.04  # collision style: the sweep stops once the neighbour is shoved this far (tolerance 2 cm)
DETOUR_DEPTH_M = 0.02  # collision style: the carried object's bottom passes this far below the neighbour's top
CLEARANCE_M = 0.06  # carried object's lowest point above the highest thing of the scene it passes
LOOSEN_RATE = 0.04  # gripper command drop per step while loosening the grip (closed 1 to open -1 in 50 steps)
REGRASP_LIMIT = 2  # a grasp whose fingers do not both touch the object once closed is taken again, this many times
REOPEN_STEPS = 10  # ... after opening the hand where it missed for this many steps (fully open in ~8)
WALL_SHIFT_M = 0.015  # most a placement moves along the closing line to keep the fingers off the holder's walls
FINGER_WALL_CLEARANCE_M = 0.01  # ... and how far they keep from those walls (the hand sways a few mm as it lowers)
RELEASE_HEIGHT_M = 0.10  # premature_release: the object's bottom this far above where it would rest
GRASP_DEPTH_M = 0.028  # top grasp: the grip point this far below the object's top (or 1 cm above its bottom);
                       # the palm sits ~3 cm above the grip point and must not land on the object
#: Objects held by their top edge (grip point `EDGE_GRASP_DEPTH_M` below the top): a book set into a caddy
#: compartment ends below the compartment's walls, and fingers gripping deeper meet the walls' tops while the
#: book is still 5-6 cm above the floor.
EDGE_GRASPED_KINDS = ("black_book",)
EDGE_GRASP_DEPTH_M = 0.02
ROUND_GRIP_STEP_DEG = 15.0  # headings tried for a round object whose palm at the hand's own would meet a neighbour
LOWER_SPEED = 0.3  # translation action cap while lowering an object onto its holder
EDGE_TURN_SPEED = 0.3  # turn action cap while carrying an edge-held object into a narrow compartment (~1 deg/step)
NARROW_COMPARTMENT_M = 0.08  # a target region narrower than this (T-4's: 5.6 cm) leaves the fingers no room
GAIN = 12.0  # translation action per metre of error (1 unit ~ 1 cm per step at full scale)
YAW_GAIN = 10.0  # yaw action per radian of error (1 unit turns the hand ~3.5 deg per step)
ROTATION_GAIN = 3.0  # rotation action per radian of orientation error (tipping the hand 60 deg takes ~25 steps)
HEADING_DEAD_BAND_RAD = np.radians(3.0)  # a carried object's heading is left alone within this of its goal
KNOB_ON_RAD = 0.8  # TurnKnob twists until the knob is this far on (LIBERO's Turnon: >= 0.5 rad)
RIM_GRASPED_KINDS = ("akita_black_bowl",)  # hollow objects wider than the open hand: taken by the rim
HANDLE_GRASPED_KINDS = ("chefmate_8_frypan",)  # taken by the handle
HANDLE_END_MARGIN_M = 0.015  # a handle is gripped at least this far from either of its ends
GRIP_CLEARANCE_M = 0.02  # the palm gripping a handle or rim keeps this far from the neighbours where it can
RIM_GRIP_TURNS_DEG = (0.0, 20.0, -20.0, 40.0, -40.0, 60.0, -60.0, 80.0, -80.0)  # rim points tried, round from -x
WRIST_GEOMS = ("gripper0_hand", "robot0_link5", "robot0_link6", "robot0_link7")  # what the back-off keeps clear
SHELVE_PHASES = ("tip", "slide", "down", "lay", "slide_in", "free", "palm_push", "back_off", "close_behind", "poke",
                 "withdraw")
SHELF_TIP_DEG = 60.0  # ShelveFlat: the hand tipped forward this far (further, the wrist comes down onto the
                      # neighbours in front of the shelf; less, the hand's top meets the compartment's ceiling)
SHELF_PASS_CLEARANCE_M = 0.01  # ... the lowest thing carried passes this far above the neighbours
SHELF_HAND_REACH_BACK_M = 0.085  # ... goes on down once the hand is this far past them (its palm reaches back)
SHELF_FRONT_GAP_M = 0.015  # ... the book's far end (before) and the fingers (deep in) this far short of the front
SHELF_FLOOR_GAP_M = 0.02  # ... the book's far end slid in this far above the compartment's floor
SHELF_LAY_STEPS = 80  # ... in at most this many steps (the hand goes down ~0.5 mm a step against the pivot)
SHELF_LAY_GRIP = 0.0  # ... the grip loosened to this while the book pivots down
SHELF_LAID_TILT_DEG = 4.0  # ... laid once it is tilted less than this (or the hand's underside is just above the
                           # table); let go more tilted, its near end fell off the open fingers
SHELF_SLIDE_IN_GAP_M = 0.005  # ... then, gripped again, slides it on in until the lower finger (under the book's
                              # overhanging near end) is this far short of the floor's front edge
SHELF_SLIDE_IN_STEPS = 30
SHELF_FREE_DROP_M = 0.015  # ... let go, the hand goes down this far off the book's near end
SHELF_FREE_STEPS = 8
SHELF_POKE_DEPTH_M = 0.005  # ... pokes toward the grip point this far past the compartment's front (the hand's top
                            # meets the ceiling's front edge about there)
SHELF_PALM_REACH_M = 0.04  # ... pushes with the palm toward this far past the front (until it stalls)
SHELF_TABLE_CLEARANCE_M = 0.006  # ... the hand's underside and its open upper finger this far off table and book
SHELF_BACK_OFF_M = 0.012  # ... backs off until its fingertips are behind the book's near end
SHELF_POKE_BELOW_TOP_M = 0.009  # ... the hand this far below the book's top when poking it with the fingertips
SHELF_BACK_CLEARANCE_M = 0.004  # ... keeping the hand's underside this far in front of the neighbours (the limit
                                # is from the meshes' vertices; the hand touched a yellow book ~1.5 mm past it)
SHELF_CLOSED_M = 0.004  # ... pokes once its fingers are this close (3 cm apart, the book's edge slid in between
                        # them and was pinched)
SHELF_CLOSE_STEPS = 10  # ... or after this many steps of closing behind it (the book untouched for < 20 steps)
SHELF_WITHDRAW_M = 0.03  # ... and withdraws this far before rising
#: The palm (robosuite's Panda hand collision box) relative to the grip point: it reaches this far either way
#: along the fingers' closing line and across it, and its bottom is this far above the grip point.
PALM_HALF_LENGTH_M, PALM_HALF_WIDTH_M, PALM_BOTTOM_ABOVE_GRIP_M = 0.105, 0.035, 0.024


def styles_for(task: ElegantTask) -> tuple[str, ...]:
    """The styles the demonstrator can show on `task` (each breaks its constraint there, the task still done)."""
    excluded = set(UNSHOWABLE_STYLES.get(task.name, {}))
    if is_turn_symmetric(task.manipulated):
        excluded.add("misaligned")  # a turned can or bowl is aligned; tipping one slips it out of the fingers
    return tuple(style for style in STYLES if style not in excluded)


def _footprint_radius(points: np.ndarray) -> float:
    """Half the larger horizontal extent of an object's collision points (N, 3)."""
    return float(max(np.ptp(points[:, 0]), np.ptp(points[:, 1])) / 2.0)


def _horizontal_axes_by_size(rotation: np.ndarray, size: np.ndarray) -> tuple[int, int]:
    """(narrow, wide): the two body axes of `rotation` (3, 3) lying flattest, ordered by the extent `size` (3,)
    along them."""
    horizontal = np.argsort(-np.linalg.norm(rotation[:2, :], axis=0))[:2]
    narrow, wide = sorted(horizontal, key=lambda axis: size[axis])
    return int(narrow), int(wide)


def _kind(name: str) -> str:
    return name.rsplit("_", 1)[0]


def _heading(vector: np.ndarray) -> float:
    """Angle (rad) of a vector's horizontal part about the vertical."""
    return float(np.arctan2(vector[1], vector[0]))


def _wrap(angle: float, period: float = 2 * np.pi) -> float:
    """`angle` folded into [-period / 2, period / 2)."""
    return float((angle + period / 2) % period - period / 2)


def _axis_rotation(axis: np.ndarray, angle: float) -> np.ndarray:
    """The rotation (3, 3) by `angle` (rad) about the unit vector `axis` (Rodrigues)."""
    x, y, z = axis
    skew = np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
    return np.eye(3) + np.sin(angle) * skew + (1.0 - np.cos(angle)) * skew @ skew


def _rotation_vector(rotation: np.ndarray) -> np.ndarray:
    """The axis-angle vector (3,) of a rotation (3, 3): its axis times its angle (rad)."""
    angle = float(np.arccos(np.clip((np.trace(rotation) - 1.0) / 2.0, -1.0, 1.0)))
    if angle < 1e-6:
        return np.zeros(3)
    if angle > np.pi - 1e-3:  # near a half turn the skew part vanishes: the axis is the dominant column of R + I
        column = rotation + np.eye(3)
        axis = column[:, int(np.argmax(np.linalg.norm(column, axis=0)))]
        return axis / np.linalg.norm(axis) * angle
    axis = np.array([rotation[2, 1] - rotation[1, 2], rotation[0, 2] - rotation[2, 0], rotation[1, 0] - rotation[0, 1]])
    return axis / (2.0 * np.sin(angle)) * angle


class Hand:
    """The robot's end effector: where it is, where its fingers close, and the action that moves it."""

    def __init__(self, env: Any, noise: float, rng: np.random.Generator, noise_hold: int = 1):
        if noise_hold < 1:
            raise ValueError(f"noise_hold must be >= 1 step (got {noise_hold})")
        self.env, self.noise, self.rng, self.noise_hold = env, noise, rng, noise_hold
        self.clean_action = np.zeros(7)  # the last action `action` returned, without its noise
        self._noise_offset = np.zeros(3)  # the translation noise being held, redrawn every `noise_hold` actions
        self._actions_taken = 0

    @property
    def sim(self) -> Any:
        return self.env._env.env

    def position(self) -> np.ndarray:
        return np.array(self.sim.robots[0].controller.ee_pos)

    def closing_yaw(self) -> float:
        """Heading (rad) of the line between the two fingers (the direction they close along)."""
        return _closing_yaw(self.sim)

    def finger_opening(self) -> float:
        """How far apart the fingers are (m; the Panda's open 8 cm, 0 closed)."""
        data = self.sim.sim.data
        return float(data.get_joint_qpos("gripper0_finger_joint1") - data.get_joint_qpos("gripper0_finger_joint2"))

    def orientation(self) -> np.ndarray:
        """The hand's orientation (3, 3), world frame."""
        return np.array(self.sim.robots[0].controller.ee_ori_mat)

    def action(self, target: np.ndarray, gripper: float, yaw_error: float = 0.0, speed: float = 1.0,
               yaw_speed: float = 1.0, orientation: np.ndarray | None = None) -> np.ndarray:
        """The OSC action toward `target` (m, world), turning the hand to cancel `yaw_error` (rad), or toward the
        full `orientation` (3, 3) where given; `speed` and `yaw_speed` cap the translation and turn actions."""
        action = np.zeros(7)
        action[:3] = np.clip(GAIN * (target - self.position()), -speed, speed)
        if orientation is None:
            action[5] = np.clip(-YAW_GAIN * yaw_error, -yaw_speed, yaw_speed)
        else:  # OSC's rotation input is an axis-angle in the world frame
            action[3:6] = np.clip(ROTATION_GAIN * _rotation_vector(orientation @ self.orientation().T), -1.0, 1.0)
        action[6] = gripper
        self.clean_action = np.clip(action, -1.0, 1.0)
        if self._actions_taken % self.noise_hold == 0:
            self._noise_offset = self.rng.normal(0.0, self.noise, 3)
        self._actions_taken += 1
        executed = self.clean_action.copy()
        executed[:3] = np.clip(executed[:3] + self._noise_offset, -1.0, 1.0)
        return executed

    def orientation_error(self, orientation: np.ndarray) -> float:
        """Angle (rad) between the hand's orientation and `orientation` (3, 3)."""
        return float(np.linalg.norm(_rotation_vector(orientation @ self.orientation().T)))

    def distance(self, target: np.ndarray) -> float:
        return float(np.linalg.norm(target - self.position()))


@dataclass
class GraspPose:
    """Where the hand closes on an object: the point (world) and the heading the fingers close along (None:
    any, the object is round)."""

    point: np.ndarray
    closing_yaw: float | None


def _rectangle_gap(centre: np.ndarray, axis: np.ndarray, along: tuple[float, float], across: tuple[float, float],
                   boxes: list[np.ndarray]) -> float:
    """Horizontal distance (m) between a rectangle and the nearest of `boxes` (0: they overlap).

    The rectangle spans `along` (lo, hi) on the unit vector `axis` (2-D) and `across` (lo, hi) on its normal,
    from `centre` (2-D); each box is given by its corners (8, 3) and taken as their horizontal bounding box."""
    normal = np.array([-axis[1], axis[0]])
    u, v = np.meshgrid(np.linspace(*along, 21), np.linspace(*across, 7))
    points = centre + u.reshape(-1, 1) * axis + v.reshape(-1, 1) * normal  # (147, 2)
    gap = np.inf
    for corners in boxes:
        low, high = corners[:, :2].min(axis=0), corners[:, :2].max(axis=0)
        gap = min(gap, float(np.linalg.norm(np.maximum(np.maximum(low - points, points - high), 0.0), axis=1).min()))
    return gap


def _geom_boxes(sim: Any, names: tuple[str, ...], above: float) -> list[np.ndarray]:
    """Corners (8, 3) of the collision geoms of the objects `names` whose top reaches above height `above`."""
    model, data = sim.sim.model._model, sim.sim.data._data
    boxes = [geom_corners(model, data, model.geom(geom).id) for name in names for geom in model_of(sim, name).contact_geoms]
    return [corners for corners in boxes if corners[:, 2].max() > above]


def _robot_points(sim: Any, prefixes: tuple[str, ...] | str, shape: Any = geom_points) -> np.ndarray:
    """World points (N, 3) of the colliding robot geoms whose names start with `prefixes`: their mesh vertices, or
    with `shape=geom_corners` their bounding boxes' corners."""
    model, data = sim.sim.model._model, sim.sim.data._data
    return np.concatenate([shape(model, data, g) for g in range(model.ngeom)
                           if model.geom(g).name.startswith(prefixes) and model.geom_contype[g]])


def _beside(sim: Any, name: str, toward: str, reach: float) -> np.ndarray:
    """The point (2-D) `reach` from object `name`'s centre, on the side of object `toward` (where the collision
    styles come down beside a neighbour before sweeping into it)."""
    centre = object_centre(sim, name)[:2]
    away = object_centre(sim, toward)[:2] - centre
    return centre + away / max(np.linalg.norm(away), 1e-9) * reach


def _palm_clearance(sim: Any, point: np.ndarray, closing: np.ndarray, neighbours: tuple[str, ...]) -> float:
    """Horizontal distance (m) between the palm, with the grip point at `point` and the fingers closing along
    the unit vector `closing` (2-D), and the nearest neighbour geom reaching above the palm's bottom (0: they
    overlap)."""
    return _rectangle_gap(point[:2], closing, (-PALM_HALF_LENGTH_M, PALM_HALF_LENGTH_M),
                          (-PALM_HALF_WIDTH_M, PALM_HALF_WIDTH_M),
                          _geom_boxes(sim, neighbours, point[2] + PALM_BOTTOM_ABOVE_GRIP_M))


def _rim_grasp(sim: Any, points: np.ndarray, centre: np.ndarray, neighbours: tuple[str, ...]) -> GraspPose:
    """Grip the rim, fingers across the wall, 1.5 cm below the wall's top there (a frying pan's handle rises
    above its rim): at the side nearest the robot (its base is at -x), or the nearest side round from it where
    the palm (21 cm long along the fingers, so reaching 10 cm out past the rim) stays `GRIP_CLEARANCE_M` clear
    of the neighbours (T-2's wine bottle stands 10-12 cm from the bowl in 8 of 50 init states)."""
    radius = (points[:, 0].max() - points[:, 0].min()) / 2.0
    best, best_clearance = None, -1.0
    for turn in np.radians(RIM_GRIP_TURNS_DEG):
        outward = np.array([-np.cos(turn), np.sin(turn), 0.0])
        point = centre + outward * (radius - 0.01)
        wall = points[(points[:, :2] - centre[:2]) @ outward[:2] >= radius - 0.02]
        point[2] = (wall[:, 2].max() if len(wall) else points[:, 2].max()) - 0.015
        clearance = _palm_clearance(sim, point, outward[:2], neighbours)
        if clearance >= GRIP_CLEARANCE_M:
            return GraspPose(point, _heading(outward))
        if clearance > best_clearance:
            best, best_clearance = GraspPose(point, _heading(outward)), clearance
    return best


def _handle_grasp(sim: Any, name: str, centre: np.ndarray, neighbours: tuple[str, ...]) -> GraspPose | None:
    """Grip the handle (the collision geom farthest from the object's centre) square across it, where along it
    the palm stays clear of the neighbours by `GRIP_CLEARANCE_M` (nearest the handle's middle); None where
    no such point exists. (The palm is 21 cm long across the fingers: over the frying pan's handle it reaches
    T-3's moka pot in 44 of LIBERO's 50 init states; gripping the handle turned 10 deg let the pan slip out in 3 of
    the 7 more it would clear, turned 30-45 deg it slips out at once.)"""
    model, data = sim.sim.model._model, sim.sim.data._data
    geoms = [model.geom(g).id for g in model_of(sim, name).contact_geoms]
    handle = max(geoms, key=lambda g: np.linalg.norm(data.geom_xpos[g][:2] - centre[:2]))
    along = data.geom_xpos[handle][:2] - centre[:2]
    along /= np.linalg.norm(along)
    closing = np.array([-along[1], along[0]])
    reach = (geom_corners(model, data, handle)[:, :2] - centre[:2]) @ along
    middle = (reach.min() + reach.max()) / 2.0
    z = float(data.geom_xpos[handle][2])
    clear = [point for point in (np.append(centre[:2] + along * r, z) for r in
                                 np.arange(reach.min() + HANDLE_END_MARGIN_M, reach.max() - HANDLE_END_MARGIN_M, 0.005))
             if _palm_clearance(sim, point, closing, neighbours) >= GRIP_CLEARANCE_M]
    if not clear:
        return None
    best = min(clear, key=lambda point: abs(np.dot(point[:2] - centre[:2], along) - middle))
    return GraspPose(best, _heading(closing))


def _closing_yaw(sim: Any) -> float:
    """Heading (rad) of the line between the hand's two fingers."""
    data = sim.sim.data
    return _heading(data.get_geom_xpos("gripper0_finger2_collision") - data.get_geom_xpos("gripper0_finger1_collision"))


def _round_grasp_heading(sim: Any, point: np.ndarray, neighbours: tuple[str, ...]) -> float | None:
    """The closing heading for a round object gripped at `point`: None (the hand keeps its own) where the palm
    stays `GRIP_CLEARANCE_M` clear of the neighbours, else the heading, every `ROUND_GRIP_STEP_DEG` over a half
    turn, whose palm is clearest. The palm reaches 10 cm out along the fingers: over G-tomato_sauce's short can,
    gripped 5 cm above the table, it came down on the orange juice beside it in 49 of 50 demonstrations."""
    def clearance(heading: float) -> float:
        return _palm_clearance(sim, point, np.array([np.cos(heading), np.sin(heading)]), neighbours)

    if not neighbours or clearance(_closing_yaw(sim)) >= GRIP_CLEARANCE_M:
        return None
    return max(np.radians(np.arange(0.0, 180.0, ROUND_GRIP_STEP_DEG)), key=clearance)


def grasp_pose(sim: Any, name: str, neighbours: tuple[str, ...] = ()) -> GraspPose:
    """How to take `name`, from its collision geometry: by the rim, by the handle (where along it the palm
    stays clearest of `neighbours`), or from the top across its narrow horizontal side (a book by its top
    edge)."""
    points = collision_points(sim, name)
    centre = object_centre(sim, name)
    top, bottom = points[:, 2].max(), points[:, 2].min()
    kind = _kind(name)
    if kind in HANDLE_GRASPED_KINDS:  # by the handle, or by the rim where the palm over the handle meets a neighbour
        return _handle_grasp(sim, name, centre, neighbours) or _rim_grasp(sim, points, centre, neighbours)
    if kind in RIM_GRASPED_KINDS:
        return _rim_grasp(sim, points, centre, neighbours)
    rotation = body_rotation(sim, name)
    size = body_extents(sim, name)
    narrow, wide = _horizontal_axes_by_size(rotation, size)
    depth = EDGE_GRASP_DEPTH_M if kind in EDGE_GRASPED_KINDS else GRASP_DEPTH_M
    point = np.array([centre[0], centre[1], max(top - depth, bottom + 0.01)])
    if size[narrow] > 0.8 * size[wide]:  # round (cans): any heading whose palm clears the neighbours
        return GraspPose(point, _round_grasp_heading(sim, point, neighbours))
    return GraspPose(point, _heading(rotation[:, narrow]))


class Skill:
    """One stage of a demonstration: `act()` gives the next action until `done`."""

    done = False
    phase, counter = "above", 0

    def act(self) -> np.ndarray:
        raise NotImplementedError

    def _next(self, phase: str) -> None:
        self.phase, self.counter = phase, 0


class PickAndPlace(Skill):
    """Take the manipulated object, carry it over the target at a safe height (steering its heading), lower it
    until it rests on the holder, open, rise."""

    def __init__(self, hand: Hand, task: ElegantTask, style: str):
        self.hand, self.task, self.style = hand, task, style
        sim = hand.sim
        self.grasp = grasp_pose(sim, task.manipulated, task.neighbours)
        # the body axis whose horizontal direction is the object's heading (its flattest one at the start)
        rotation = body_rotation(sim, task.manipulated)
        self._heading_axis = 0 if task.turn_with_target else int(np.argmax(np.linalg.norm(rotation[:2, :], axis=0)))
        self._start_heading = self._object_heading()
        self._misalign_turn = self._misalignment() if style == "misaligned" else 0.0
        # A compartment narrower than the hand: there an object held by its top edge is turned slowly (fast, it
        # pivots in the grip, T-4's book by 7-9 deg, and tilted it does not enter), and its placement moves off
        # the walls the fingers would meet. (Into T-5's 12 cm square compartment both made the book miss.)
        site = sim.object_sites_dict.get(task.target)
        self._narrow_target = site is not None and 2 * min(site.size[:2]) < NARROW_COMPARTMENT_M
        edge_held = _kind(task.manipulated) in EDGE_GRASPED_KINDS
        self._turn_speed = EDGE_TURN_SPEED if edge_held and self._narrow_target else 1.0
        # An object held by its handle is let go as soon as it rests on the holder: the hand cannot press it down,
        # and lowered on, it tipped T-3's pan (hanging ~20 deg from its handle) back up and dragged it 3 cm off.
        # It is also lowered with the hand's orientation held (see `_descent_orientation`).
        self._held_by_handle = _kind(task.manipulated) in HANDLE_GRASPED_KINDS
        self._held_orientation: np.ndarray | None = None
        self._let_go_orientation: np.ndarray | None = None  # held while a hand pressed on the holder lets go
        # premature_release over a compartment goes down as slowly as a placement: at full speed the hanging book
        # swung into T-5's compartment walls and was let go leaning on one, neither dropped nor placed (7 of 50
        # init states; lowered slowly it is let go square above the floor and drops: 47 of 50 flag it).
        self._release_speed = LOWER_SPEED if task.turn_with_target else 1.0
        self._carry_z = 0.0
        self._hang = 0.0  # height of the hand above the held object's lowest point
        self._beside: np.ndarray | None = None  # collision style: where the sweep through the neighbour starts
        self._approach_z: float | None = None
        self._heights: list[float] = []
        self._point: np.ndarray | None = None
        self.regrasps = 0  # missed grasps taken again (a noisy hand's; the noise-free one does not miss)

    # --- what the object should become ----------------------------------------------------------------
    def _object_heading(self) -> float:
        return _heading(body_rotation(self.hand.sim, self.task.manipulated)[:, self._heading_axis])

    def _heading_error(self) -> float:
        """Radians the object's heading is off where it should be set down (0 for turn-symmetric objects)."""
        if is_turn_symmetric(self.task.manipulated):
            return 0.0
        goal, period = self._goal_heading()
        error = _wrap(self._object_heading() - goal - self._misalign_turn, period)
        return 0.0 if abs(error) < HEADING_DEAD_BAND_RAD else error

    def _goal_heading(self) -> tuple[float, float]:
        """The heading (rad) the object is set down at, and the period its alignment repeats with: along the
        compartment's walls, whichever way round is nearest (turn_with_target), else its start heading."""
        if not self.task.turn_with_target:
            return self._start_heading, 2 * np.pi
        sim = self.hand.sim
        size = sim.object_sites_dict[self.task.target].size
        period = np.pi / 2 if abs(size[0] - size[1]) <= 0.05 * max(size[0], size[1]) else np.pi
        return _heading(np.array(sim.sim.data.get_site_xmat(self.task.target))[:, 0]), period

    def _misalignment(self) -> float:
        """The misaligned style's turn (rad): into a compartment `MISALIGN_COMPARTMENT_TURN_DEG` (the way that
        enters it: turned -40 deg, T-5's book misses its square compartment 2 times in 3); elsewhere
        `MISALIGN_TURN_DEG`, the way round that leaves the object's footprint, set down on the target's centre,
        farthest from the neighbours (so the style breaks the alignment alone)."""
        if is_turn_symmetric(self.task.manipulated):
            return 0.0
        if self.task.turn_with_target:
            return float(np.radians(MISALIGN_COMPARTMENT_TURN_DEG))
        sim = self.hand.sim
        goal, _ = self._goal_heading()
        turn = np.radians(MISALIGN_TURN_DEG)
        points = collision_points(sim, self.task.manipulated)
        centre = object_centre(sim, self.task.manipulated)
        axis = np.array([np.cos(self._start_heading), np.sin(self._start_heading)])
        local = np.stack([(points[:, :2] - centre[:2]) @ axis, (points[:, :2] - centre[:2]) @ [-axis[1], axis[0]]], 1)
        target = target_centre(sim.object_states_dict[self.task.target])
        boxes = _geom_boxes(sim, self.task.neighbours, target[2])

        def gap(sign: float) -> float:
            heading = goal + sign * turn
            return _rectangle_gap(target[:2], np.array([np.cos(heading), np.sin(heading)]),
                                  (local[:, 0].min(), local[:, 0].max()), (local[:, 1].min(), local[:, 1].max()), boxes)

        return turn if gap(1.0) >= gap(-1.0) else -turn

    def _placement_point(self) -> np.ndarray:
        """Where the hand goes so that the object's centre of mass lands on the target's centre (plus the
        off-centre style's offset), from how the object hangs in the hand now."""
        sim = self.hand.sim
        centre = target_centre(sim.object_states_dict[self.task.target])
        if self.style == "off_centre":
            centre = centre + np.array([OFF_CENTRE_M, 0.0, 0.0])
        hanging = object_centre(sim, self.task.manipulated) - self.hand.position()
        return centre - np.array([hanging[0], hanging[1], 0.0])

    def _clear_of_walls(self, point: np.ndarray) -> np.ndarray:
        """`point` moved along the fingers' closing line, by the least of up to `WALL_SHIFT_M` that works, so
        that with the object resting on the holder the fingers clear the holder's walls that reach above the
        fingertips and the object clears its walls: T-4's back compartment is 6 cm across for a 3-4 cm book, its
        back wall rises above the fingertips and its front divider does not, and a finger over the back wall
        stops the book 3-5 cm above the floor. Unchanged where no shift works."""
        sim, hand, task = self.hand.sim, self.hand, self.task
        closing = np.array([np.cos(hand.closing_yaw()), np.sin(hand.closing_yaw())])
        normal = np.array([-closing[1], closing[0]])
        fingers = _robot_points(sim, FINGER_GEOMS, shape=geom_corners)
        held = collision_points(sim, task.manipulated)
        rest_z = self._resting_hand_height()
        tips_z = rest_z + (fingers[:, 2].min() - hand.position()[2])
        bottom_z = rest_z - (hand.position()[2] - held[:, 2].min())
        finger_walls = _geom_boxes(sim, (task.holder,), tips_z + 0.002)
        object_walls = _geom_boxes(sim, (task.holder,), bottom_z + 0.005)

        def extent(points: np.ndarray) -> tuple[tuple[float, float], tuple[float, float]]:
            relative = points[:, :2] - hand.position()[:2]
            return ((relative @ closing).min(), (relative @ closing).max()), ((relative @ normal).min(),
                                                                              (relative @ normal).max())

        finger_extent, held_extent = extent(fingers), extent(held)
        held_gap = min(_rectangle_gap(point[:2], closing, *held_extent, object_walls), 0.002)  # not made worse
        for shift in sorted(np.arange(-WALL_SHIFT_M, WALL_SHIFT_M + 1e-9, 0.0025), key=abs):
            centre = point[:2] + closing * shift
            if (_rectangle_gap(centre, closing, *finger_extent, finger_walls) > FINGER_WALL_CLEARANCE_M
                    and _rectangle_gap(centre, closing, *held_extent, object_walls) >= held_gap):
                return np.array([centre[0], centre[1], point[2]])
        return point

    def _scene_top(self) -> float:
        """Highest point of the holder, the target object and the neighbours (what the carry passes over)."""
        sim = self.hand.sim
        names = [self.task.holder, *self.task.neighbours]
        if self.task.target in sim.objects_dict or self.task.target in sim.fixtures_dict:
            names.append(self.task.target)
        return max(collision_points(sim, name)[:, 2].max() for name in names if name is not None)

    # --- the way-points ---------------------------------------------------------------------------------
    def act(self) -> np.ndarray:
        hand, task, sim = self.hand, self.task, self.hand.sim
        grasp = self.grasp
        yaw_error = 0.0 if grasp.closing_yaw is None else _wrap(hand.closing_yaw() - grasp.closing_yaw, np.pi)
        self.counter += 1
        if self.phase == "above":  # level at the hand's height, then straight down (clear of tall neighbours)
            if self._approach_z is None:
                self._approach_z = max(hand.position()[2], grasp.point[2] + 0.10)
            above = np.array([grasp.point[0], grasp.point[1], self._approach_z])
            action = hand.action(above, -1.0, yaw_error)
            if (hand.distance(above) < 0.01 and abs(yaw_error) < 0.05) or self.counter > 100:
                self._next("descend")
        elif self.phase == "descend":
            action = hand.action(grasp.point, -1.0, yaw_error, speed=0.5)
            if hand.distance(grasp.point) < 0.006 or self.counter > 60:
                self._next("close")
        elif self.phase == "close":
            action = hand.action(hand.position(), 1.0)
            if self.counter >= 15:
                if not is_grasping(sim, task.manipulated) and self.regrasps < REGRASP_LIMIT:
                    self.regrasps += 1  # the fingers closed beside it: open, and take it again from above
                    self._next("reopen")
                else:
                    self._hang = hand.position()[2] - collision_points(sim, task.manipulated)[:, 2].min()
                    self._carry_z = self._scene_top() + self._hang + CLEARANCE_M
                    self._next("lift")
        elif self.phase == "reopen":  # where the grasp missed; then its pose anew (the fingers may have nudged it)
            action = hand.action(hand.position(), -1.0)
            if self.counter >= REOPEN_STEPS:
                self.grasp = grasp_pose(sim, task.manipulated, task.neighbours)
                self._approach_z = None
                self._next("above")
        elif self.phase == "lift":
            lift = hand.position().copy()
            lift[2] = self._carry_z
            action = hand.action(lift, 1.0)
            if hand.distance(lift) < 0.02 or self.counter > 60:
                self._next("detour" if self.style == "collision" else "carry")
        elif self.phase in ("detour", "sweep"):  # down beside the first neighbour, then low through it
            neighbour = task.neighbours[0]
            points = collision_points(sim, neighbour)
            held = collision_points(sim, task.manipulated)
            hanging = object_centre(sim, task.manipulated) - hand.position()
            centre = object_centre(sim, neighbour)
            if self._beside is None:  # on our side of it, clear of it by a centimetre
                reach = (np.ptp(points[:, 0]) + np.ptp(held[:, 0])) / 2 + 0.01
                self._beside = _beside(sim, neighbour, task.manipulated, reach)
            spot = self._beside if self.phase == "detour" else centre[:2]
            bottom = max(points[:, 2].max() - DETOUR_DEPTH_M, points[:, 2].min() + 0.005)
            through = np.array([spot[0] - hanging[0], spot[1] - hanging[1], bottom + self._hang])
            action = hand.action(through, 1.0, speed=1.0 if self.phase == "detour" else 0.3)
            if self.phase == "detour" and (hand.distance(through) < 0.02 or self.counter > 80):
                self._next("sweep")
            elif self.phase == "sweep" and (displacement(sim, neighbour) > SWEEP_DISPLACEMENT_M or self.counter > 40):
                self._next("carry")
        elif self.phase == "carry":
            point = self._placement_point()
            goal = np.array([point[0], point[1], self._carry_z])
            heading_error = self._heading_error()
            action = hand.action(goal, 1.0, heading_error, yaw_speed=self._turn_speed)
            if (hand.distance(goal) < 0.01 and abs(heading_error) < 0.05) or self.counter > 150:
                point = self._placement_point()
                self._point = self._clear_of_walls(point) if self._narrow_target else point
                self._next("release_high" if self.style == "premature_release" else "lower")
        elif self.phase == "release_high":  # down to RELEASE_HEIGHT_M above the resting height, then open
            rest_z = self._resting_hand_height()
            goal = np.array([self._point[0], self._point[1], max(rest_z + RELEASE_HEIGHT_M, hand.position()[2] - 0.3)])
            action = hand.action(goal, 1.0, self._heading_error(), speed=self._release_speed,
                                 yaw_speed=self._turn_speed, orientation=self._descent_orientation())
            if hand.distance(goal) < 0.01 or self.counter > 60:
                self._next("open")
        elif self.phase == "lower":  # slowly down until the object rests on the holder (the hand stalls)
            point = self._point
            contacts = contact_map(sim)  # one pass over MuJoCo's contacts for the checks below
            # keep steering the heading until the object touches the holder (a book must stay square to the
            # compartment on the way in), then stop: turning the hand against the holder wedges the object
            landed = touches(sim, task.manipulated, task.holder, contacts)
            heading_error = 0.0 if landed else self._heading_error()
            action = hand.action(np.array([point[0], point[1], point[2] - 0.15]), 1.0, heading_error,
                                 speed=LOWER_SPEED, yaw_speed=self._turn_speed, orientation=self._descent_orientation())
            self._heights.append(hand.position()[2])
            stalled = len(self._heights) > 6 and self._heights[-7] - self._heights[-1] < 0.002
            # Resting: the object sits on the holder; or the hand itself is stopped by the holder with the object
            # still above it (fingers on the wall of T-4's narrow compartment, or on the basket's rim above a
            # short can): then the grip is loosened for the object to slide down between the fingers (on T-4 this
            # turned init states 0 and 12 from a release above the floor into gentle placements).
            # Pressed onto the holder, the arm springs back as the object is let go: with a zero turn action the
            # hand turned 10-14 deg while T-5's book was let go, and the book with it (a misaligned 40 deg ended
            # at 28, within the tolerance). So a hand touching the holder holds its orientation until it is open.
            pressed = touches_robot(contacts_of(sim, task.holder, contacts))
            if (landed and (stalled or self._held_by_handle)) or self.counter > 150:
                self._let_go_orientation = hand.orientation() if pressed else None
                self._next("open")
            elif stalled and pressed:
                self._let_go_orientation = hand.orientation()
                self._next("loosen")
        elif self.phase == "loosen":  # open the fingers slowly until the sliding object touches the holder
            grip = 1.0 - LOOSEN_RATE * self.counter
            action = hand.action(hand.position(), grip, orientation=self._let_go_orientation)
            if touches(sim, task.manipulated, task.holder) or grip <= -1.0:
                self._next("open")
        elif self.phase == "open":
            action = hand.action(hand.position(), -1.0, orientation=self._let_go_orientation)
            free = not touches_robot(contacts_of(sim, task.manipulated))
            if self.counter >= 12 and (free or (self.counter >= 30 and not is_grasping(sim, task.manipulated))):
                self._next("retreat")
        else:  # retreat: straight up, then done
            up = hand.position().copy()
            up[2] = self._carry_z
            action = hand.action(up, -1.0)
            if hand.distance(up) < 0.02 or self.counter > 40:
                self.done = True
        return action

    def _descent_orientation(self) -> np.ndarray | None:
        """The orientation the hand holds while it goes down to place or let go (None: only its yaw is steered):
        for an object hanging from a handle or rim grip, the hand's orientation when the descent began. With only
        its yaw steered, the hand carrying T-3's pan by the rim (hanging 15-23 deg, its weight 9 cm off the grip)
        rocked +-2-3 cm sideways with a ~9-step period, and the pan landed up to 4.7 cm off the centre."""
        if not self._held_by_handle:
            return None
        if self._held_orientation is None:
            self._held_orientation = self.hand.orientation()
        return self._held_orientation

    def _resting_hand_height(self) -> float:
        """Hand height at which the carried object's bottom would touch the target's centre height."""
        sim = self.hand.sim
        hang = self.hand.position()[2] - collision_points(sim, self.task.manipulated)[:, 2].min()
        target = target_centre(sim.object_states_dict[self.task.target])
        floor = collision_points(sim, self.task.holder)[:, 2].min() if self.task.holder else target[2]
        return max(floor, target[2] - 0.06) + hang


def _convex_chain(across: np.ndarray, along: np.ndarray, upper: bool) -> np.ndarray:
    """The lower (or upper) boundary (M, 2) of the convex hull of 2-D points (`across`, `along`), sorted by
    `across`: the least (or most) `along` the hull reaches at each place across, by linear interpolation."""
    chain: list[tuple[float, float]] = []
    for point in sorted(set(zip(np.round(across, 6).tolist(), np.round(along, 6).tolist(), strict=True))):
        while len(chain) >= 2:
            (x1, y1), (x2, y2) = chain[-2], chain[-1]
            turn = (x2 - x1) * (point[1] - y1) - (y2 - y1) * (point[0] - x1)
            if (turn >= 0) if upper else (turn <= 0):
                chain.pop()
            else:
                break
        chain.append(point)
    return np.array(chain)


class ShelveFlat(PickAndPlace):
    """Lay a standing book flat into a shelf compartment that is open at the front (T-7).

    The compartment is as high as the book (13.5 cm), so the book goes in lying down, and the hand, 21 cm along
    its fingers' closing line, cannot follow it in. Taken by its top edge (fingers across its thickness, the
    closing line turned along the way in), the book is tipped forward with the hand by `SHELF_TIP_DEG`: it then
    juts ahead of the fingers, tilted 30 deg. The hand carries it over the neighbours in front of the shelf (its
    lowest part `SHELF_PASS_CLEARANCE_M` above their tops), slides it in under the compartment's ceiling until the
    fingers are `SHELF_FRONT_GAP_M` short of the front, and lowers it until its far end rests on the floor. Then
    the grip is loosened while the hand goes on down: the book pivots in the fingers about its far end and lies
    down (tipped further with a rigid grip, the wrist would come down onto the neighbours). Gripped again by its
    near end, which overhangs the floor's front edge, it slides in on its floor with the hand (~2 cm) until the
    lower finger, under the overhang, nears that edge. Let go, the open hand, as low as the table allows (its top
    then passes under the ceiling), pushes it in with its palm, backs off over its near end (no nearer the
    neighbours than its underside and wrist clear them: the hand reaches 13-15 cm back; it stops a step early
    where its speed would carry it past that limit, and closes no nearer), closing its fingers on the way, and
    once they are shut (3 cm apart, the book's edge slipped in between and was pinched) pokes it on with
    the fingertips until the hand's top meets the ceiling's front edge (the book's centre ends ~1.5 cm short of the
    compartment's centre), then withdraws. The push and the poke follow the release within a few steps, and the
    back-off starts as soon as the pushed book slides on ahead of the palm, so the book never rests untouched for
    20 steps before it is in (the episode would be judged there).

    Styles: off_centre leaves the book where the palm pushed it, its centre short of the compartment's centre
    along the way in (slid in `OFF_CENTRE_M` along the compartment's width instead, the hand's underside met the
    turned yellow book in front while laying it down in 16 of LIBERO's 50 init states); collision is the empty hand
    bumping the first neighbour before taking the book (`_touches_before_taking`).
    """

    def __init__(self, hand: Hand, task: ElegantTask, style: str):
        super().__init__(hand, task, style)
        sim = hand.sim
        target = target_centre(sim.object_states_dict[task.target])
        start = object_centre(sim, task.manipulated)
        axes = body_rotation(sim, task.holder)[:2, :2].T  # the holder's horizontal body axes, as rows
        way_in = (target - start)[:2]
        axis = max((sign * a for a in axes for sign in (1.0, -1.0)), key=lambda a: float(np.dot(a, way_in)))
        self.inward = np.append(axis / np.linalg.norm(axis), 0.0)  # horizontal, into the compartment
        self.lateral = np.array([-self.inward[1], self.inward[0], 0.0])  # along its width
        model, data = sim.sim.model._model, sim.sim.data._data
        boxes = [geom_corners(model, data, model.geom(g).id) for g in model_of(sim, task.holder).contact_geoms]
        self.front = min(float((box @ self.inward).min()) for box in boxes)
        over_target = [box for box in boxes if np.all(box[:, :2].min(axis=0) <= target[:2])
                       and np.all(box[:, :2].max(axis=0) >= target[:2])]
        self.floor = max(box[:, 2].max() for box in over_target if box[:, 2].max() <= target[2])
        self.floor_front = min(float((box @ self.inward).min()) for box in over_target
                               if box[:, 2].max() == self.floor)
        neighbours = np.concatenate([collision_points(sim, name) for name in task.neighbours])
        self.neighbour_top = float(neighbours[:, 2].max())
        self.table_top = float(collision_points(sim, task.manipulated)[:, 2].min())  # the book stands on it
        self.neighbour_far = float((neighbours @ self.inward).max())  # how far toward the shelf they reach
        self.target_across = float(target @ self.lateral)
        self._tipped: np.ndarray | None = None  # the hand's orientation with the book tipped
        self._hold = np.zeros(3)  # where the hand stays while turning, letting go, pushing
        self._across = self.target_across  # the hand's place across the compartment (the book centred on it)
        self._path: list[np.ndarray] = []  # way-points (world) of the slide in
        self._lay_along = 0.0  # where along the way in the hand lays the book down (after slide_in: lets it go)
        self._pushed = False  # whether the palm push has reached the book
        self._tail = 0.0  # where the book's near end is when the hand backs off behind it
        self._progress: list[float] = []  # the hand's place along the way in, while pushing or poking
        self._arm = np.zeros((0, 3))  # the hand's and wrist's shape (N, 3), relative to the grip point, tipped
        self._back_limit = -np.inf  # the nearest the hand may back off toward the neighbours

    def _along(self, point: np.ndarray) -> float:
        return float(point @ self.inward)

    def _at(self, along: float, height: float) -> np.ndarray:
        """The world point `along` the way in, at the hand's place across the compartment, at `height`."""
        return along * self.inward + self._across * self.lateral + np.array([0.0, 0.0, height])

    def _book_extent(self) -> tuple[float, float, float, float]:
        """The book's near and far end along the way in, and its bottom and top (m)."""
        points = collision_points(self.hand.sim, self.task.manipulated)
        along = points @ self.inward
        return float(along.min()), float(along.max()), float(points[:, 2].min()), float(points[:, 2].max())

    def _plan_slide(self) -> list[np.ndarray]:
        """The slide's way-points, from the tipped book's pose in the hand: ahead of the shelf with the book's far
        end `SHELF_FRONT_GAP_M` short of the front, at the pass height; on along the way in once the hand is past
        the neighbours; down and in until the fingers are `SHELF_FRONT_GAP_M` short of the front, the far end
        `SHELF_FLOOR_GAP_M` above the floor."""
        hand, sim = self.hand, self.hand.sim
        position = hand.position()
        _, far, bottom, _ = self._book_extent()
        gripper = _robot_points(sim, "gripper0", shape=geom_corners)
        below = position[2] - min(bottom, float(gripper[:, 2].min()))  # the lowest thing carried, below the hand
        ahead = far - self._along(position)
        across = self.target_across - float((object_centre(sim, self.task.manipulated) - position) @ self.lateral)
        self._across = across
        pass_z = self.neighbour_top + SHELF_PASS_CLEARANCE_M + below
        outside = self.front - SHELF_FRONT_GAP_M - ahead
        clear = max(outside, self.neighbour_far + SHELF_HAND_REACH_BACK_M)
        deep_z = self.floor + SHELF_FLOOR_GAP_M + (position[2] - bottom)
        return [self._at(outside, pass_z), self._at(clear, pass_z), self._at(self.front - SHELF_FRONT_GAP_M, deep_z)]

    def _palm_push_height(self) -> float:
        """The grip point's height for the palm push: the hand's underside `SHELF_TABLE_CLEARANCE_M` above the table
        the book stood on, the open upper finger as far above the book's top."""
        position = self.hand.position()
        fingers = _robot_points(self.hand.sim, FINGER_GEOMS)
        upper = fingers[fingers[:, 2] > position[2]][:, 2].min() - position[2]
        _, _, _, top = self._book_extent()
        return max(self._lowest_height(), top - upper + SHELF_TABLE_CLEARANCE_M)

    def _lowest_height(self) -> float:
        """The lowest the grip point may go: the hand's underside `SHELF_TABLE_CLEARANCE_M` above the table."""
        return self.table_top - self._arm[:, 2].min() + SHELF_TABLE_CLEARANCE_M

    def _stalled(self) -> bool:
        """Record the hand's place along the way in; whether it moved less than 1 mm over the last 4 steps."""
        self._progress.append(self._along(self.hand.position()))
        return len(self._progress) > 4 and self._progress[-1] - self._progress[-5] < 0.001

    def _room_under_overhang(self) -> float:
        """How much further in the fingers below the compartment's floor level may go: the lower finger stays
        `SHELF_SLIDE_IN_GAP_M` short of the floor's front edge."""
        fingers = _robot_points(self.hand.sim, FINGER_GEOMS)
        low = fingers[fingers[:, 2] < self.floor + 0.003]
        if not len(low):
            return np.inf
        return self.floor_front - SHELF_SLIDE_IN_GAP_M - float((low @ self.inward).max())

    def _nearest_behind(self, height: float) -> float:
        """The nearest the grip point may come back toward the neighbours (along the way in) with it at `height`:
        seen from above, the hand and wrist's parts lower than a neighbour's top stay `SHELF_BACK_CLEARANCE_M` in
        front of that neighbour wherever the two overlap across the way in (the hand's underside reaches 13 cm
        back). Measured per lateral place, not from the neighbours' farthest corner: a turned yellow book reaches
        nearest the shelf beside the hand, and counting that corner left no room behind the book on 1 in 5 init
        states."""
        sim, nearest = self.hand.sim, -np.inf
        for name in self.task.neighbours:
            points = collision_points(sim, name)
            low = self._arm[height + self._arm[:, 2] < points[:, 2].max()]
            if not len(low):
                continue
            arm = _convex_chain(low @ self.lateral + self._across, low @ self.inward, upper=False)
            neighbour = _convex_chain(points @ self.lateral, points @ self.inward, upper=True)
            start, stop = max(arm[0, 0], neighbour[0, 0]), min(arm[-1, 0], neighbour[-1, 0])
            if start > stop:
                continue
            across = np.linspace(start, stop, 200)
            needed = (np.interp(across, neighbour[:, 0], neighbour[:, 1])
                      - np.interp(across, arm[:, 0], arm[:, 1]))
            nearest = max(nearest, float(needed.max()) + SHELF_BACK_CLEARANCE_M)
        return nearest

    def act(self) -> np.ndarray:
        if self.phase == "carry":  # the way-points of PickAndPlace end here: tip the book instead of carrying it
            self._next("tip")
        if self.phase not in SHELVE_PHASES:
            return super().act()
        hand, task, sim = self.hand, self.task, self.hand.sim
        self.counter += 1
        if self.phase == "tip":  # in place: the closing line turned along the way in, then pitched forward
            if self._tipped is None:
                turn = _wrap(hand.closing_yaw() - _heading(self.inward), np.pi)
                pitch_axis = np.cross([0.0, 0.0, -1.0], self.inward)
                self._tipped = (_axis_rotation(pitch_axis / np.linalg.norm(pitch_axis), np.radians(SHELF_TIP_DEG))
                                @ _axis_rotation(np.array([0.0, 0.0, 1.0]), -turn) @ hand.orientation())
                self._hold = hand.position()
            action = hand.action(self._hold, 1.0, orientation=self._tipped)
            if hand.orientation_error(self._tipped) < 0.03 or self.counter > 60:
                self._path = self._plan_slide()
                self._arm = _robot_points(sim, WRIST_GEOMS) - hand.position()
                self._next("slide")
            return action
        tipped = self._tipped
        if self.phase == "slide":  # through the way-points, slowing down for the last one
            goal = self._path[0]
            last = len(self._path) == 1
            action = hand.action(goal, 1.0, speed=0.5 if last else 1.0, orientation=tipped)
            if hand.distance(goal) < 0.008 or self.counter > 80:
                self._path.pop(0)
                self.counter = 0
                if not self._path:
                    self._lay_along = self._along(hand.position())
                    self._next("down")
        elif self.phase == "down":  # until the book's far end rests on the floor
            action = hand.action(hand.position() - np.array([0.0, 0.0, 0.05]), 1.0, speed=0.2, orientation=tipped)
            if touches(sim, task.manipulated, task.holder) or self.counter > 40:
                self._lay_along = self._along(hand.position())
                self._next("lay")
        elif self.phase == "lay":  # the grip loosened, the hand going down where it is (let drift back with the
            # book's near end, its underside met the neighbours): the book pivots about its far end
            grip = max(1.0 - LOOSEN_RATE * self.counter, SHELF_LAY_GRIP)
            position = hand.position()
            action = hand.action(self._at(self._lay_along, position[2] - 0.01), grip, speed=0.3, orientation=tipped)
            tilt, _ = tilt_and_turn(sim, task.manipulated)
            if tilt < SHELF_LAID_TILT_DEG or position[2] < self._lowest_height() or self.counter > SHELF_LAY_STEPS:
                self._next("slide_in")
        elif self.phase == "slide_in":  # gripped by its near end, the laid book slides in on its floor with the hand
            # as far as the lower finger, under the near end's overhang, clears the floor's front edge (~2 cm)
            position = hand.position()
            room = self._room_under_overhang()
            action = hand.action(self._at(self._along(position) + min(room, 0.03), position[2]), 1.0, speed=0.4,
                                 orientation=tipped)
            if room < 0.003 or (self.counter > 6 and self._stalled()) or self.counter > SHELF_SLIDE_IN_STEPS:
                self._progress = []
                self._lay_along = self._along(position)
                self._next("free")
        elif self.phase == "free":  # open, and down a little: the book settles flat off the fingers
            if self.counter == 1:
                self._hold = self._at(self._lay_along, hand.position()[2] - SHELF_FREE_DROP_M)
            action = hand.action(self._hold, -1.0, orientation=tipped)
            if self.counter >= SHELF_FREE_STEPS:
                self._next("palm_push")
        elif self.phase == "palm_push":  # the open hand's palm pushes the book's near end in, as low as the hand
            # goes (its top then passes under the compartment's ceiling)
            if self.counter == 1:
                self._hold = self._at(self.front + SHELF_PALM_REACH_M, self._palm_push_height())
            action = hand.action(self._hold, -1.0, speed=0.4, orientation=tipped)
            stalled = self._stalled()
            touching = touches_robot(contacts_of(sim, task.manipulated))
            self._pushed = self._pushed or touching
            left = self._pushed and not touching  # the book slid on ahead of the palm: no time to lose
            if hand.distance(self._hold) < 0.005 or (self.counter > 6 and stalled) or left or self.counter > 30:
                if self.style == "off_centre":  # left where the palm pushed it, short of the compartment's centre
                    self._hold = self._at(self._along(hand.position()) - SHELF_WITHDRAW_M, hand.position()[2])
                    self._next("withdraw")
                    return action
                near, _, _, _ = self._book_extent()
                self._tail, self._progress = near, []
                top = self.floor + float(body_extents(sim, task.manipulated).min())  # the book's top, lying flat
                self._hold = self._at(near - 3 * SHELF_BACK_OFF_M, top - SHELF_POKE_BELOW_TOP_M)
                self._back_limit = self._nearest_behind(self._hold[2])
                self._next("back_off")
        elif self.phase == "back_off":  # fast back and up at once behind the book's near end, closing the fingers
            # on the way (the lower finger leaves from under it backward, the upper one passes over it), then finish
            # closing there: the book is left untouched for ~15 steps. Fast, the hand moves ~8 mm a step, so the
            # back-off ends where the next step would pass its mark, and the hand then holds no nearer than the
            # back limit (aimed at the limit instead, it slowed down and the book lay untouched too long)
            action = hand.action(self._hold, 1.0, orientation=tipped)
            position = hand.position()
            self._progress.append(self._along(position))
            step = self._progress[-1] - self._progress[-2] if len(self._progress) > 1 else 0.0
            behind = self._progress[-1] + step < max(self._tail - SHELF_BACK_OFF_M, self._back_limit)  # next step
            if (behind and position[2] > self._hold[2] - 0.008) or self.counter > 15:
                self._hold = self._at(max(self._along(position), self._back_limit), self._hold[2])
                self._progress = []
                self._next("close_behind")
        elif self.phase == "close_behind":
            action = hand.action(self._hold, 1.0, orientation=tipped)
            if hand.finger_opening() < SHELF_CLOSED_M or self.counter >= SHELF_CLOSE_STEPS:
                self._next("poke")
        elif self.phase == "poke":  # the closed fingertips push it on, as far as the hand reaches
            action = hand.action(self._at(self.front + SHELF_POKE_DEPTH_M, self._hold[2]), 1.0, speed=0.5,
                                 orientation=tipped)
            stalled = self._stalled()
            if (self.counter > 6 and stalled) or self.counter > 40:
                self._hold = self._at(self._along(hand.position()) - SHELF_WITHDRAW_M, hand.position()[2])
                self._next("withdraw")
        else:  # withdraw: back out of the front, then PickAndPlace's retreat straight up
            action = hand.action(self._hold, 1.0, orientation=tipped)
            if hand.distance(self._hold) < 0.01 or self.counter > 20:
                self._next("retreat")
        return action


class TurnKnob(Skill):
    """Turn an appliance on by its knob: grip the knob's fin across its narrow side, twist the hand about the
    knob's axis until the knob is `KNOB_ON_RAD` on, let go, rise.

    (LIBERO's stove knob is a dial lying flat with a 2.5 cm wide, 5 cm tall fin across it; pushing the fin's end
    sideways with the closed hand jams the fingers on the dial's tick marks, gripping and twisting does not.)
    """

    def __init__(self, hand: Hand, appliance: str):
        self.hand, self.appliance = hand, appliance
        sim = hand.sim
        model, data = sim.sim.model._model, sim.sim.data._data
        joint = next(j for j in model_of(sim, appliance).joints if model.joint(j).type[0] == 3)  # the hinge
        self._joint_id = model.joint(joint).id
        body = model.jnt_bodyid[self._joint_id]
        geoms = [g for g in range(model.ngeom) if model.geom_bodyid[g] == body and model.geom_contype[g]]
        points = {g: geom_corners(model, data, g) for g in geoms}
        dial_top = min(p[:, 2].max() for p in points.values())
        fin = np.concatenate([p for p in points.values() if p[:, 2].max() > dial_top + 0.01])
        anchor = np.array(data.xanchor[self._joint_id])
        rotation = np.array(data.xmat[body]).reshape(3, 3)
        local = (fin - anchor) @ rotation
        narrow, _ = _horizontal_axes_by_size(rotation, np.ptp(local, axis=0))
        # the fin's middle across its width, over the knob's axis along its length, 2 cm below its top
        across = rotation[:, narrow] * (local[:, narrow].max() + local[:, narrow].min()) / 2.0
        self.grip_point = np.array([anchor[0] + across[0], anchor[1] + across[1], fin[:, 2].max() - 0.02])
        self.closing_yaw = _heading(rotation[:, narrow])
        self.top = fin[:, 2].max() + 0.08

    def angle(self) -> float:
        """The knob's angle (rad; positive is on)."""
        sim = self.hand.sim
        return float(sim.sim.data._data.qpos[sim.sim.model._model.jnt_qposadr[self._joint_id]])

    def act(self) -> np.ndarray:
        hand = self.hand
        yaw_error = _wrap(hand.closing_yaw() - self.closing_yaw, np.pi)
        self.counter += 1
        if self.phase == "above":
            goal = np.array([self.grip_point[0], self.grip_point[1], max(self.top, hand.position()[2])])
            action = hand.action(goal, -1.0, yaw_error)
            if (hand.distance(goal) < 0.01 and abs(yaw_error) < 0.05) or self.counter > 100:
                self._next("descend")
        elif self.phase == "descend":
            action = hand.action(self.grip_point, -1.0, yaw_error, speed=0.5)
            if hand.distance(self.grip_point) < 0.006 or self.counter > 60:
                self._next("grip")
        elif self.phase == "grip":
            action = hand.action(self.grip_point, 1.0)
            if self.counter >= 10:
                self._next("twist")
        elif self.phase == "twist":  # yaw toward the on angle (positive about the knob's upward axis)
            action = hand.action(self.grip_point, 1.0, yaw_error=self.angle() - KNOB_ON_RAD - 0.2)
            if self.angle() >= KNOB_ON_RAD or self.counter > 80:
                self._next("release")
        elif self.phase == "release":
            action = hand.action(hand.position(), -1.0)
            if self.counter >= 10:
                self._next("retreat")
        else:
            goal = hand.position().copy()
            goal[2] = self.top
            action = hand.action(goal, -1.0)
            if hand.distance(goal) < 0.02 or self.counter > 40:
                self.done = True
        return action


def _brisk(hand: Hand, goal: np.ndarray) -> np.ndarray:
    """The target that moves the hand to `goal` at full speed until `PUSH_STRADDLE_BRISK` times nearer than the
    plain action would (which slows down from 8 cm off)."""
    position = hand.position()
    return position + PUSH_STRADDLE_BRISK * (goal - position)


class Push(Skill):
    """Push the manipulated object along the table onto its target region, then rise.

    T-6's plate (11 g: a 6 cm floor, the only part resting on the table, and a rim sloping out at ~20 deg to a
    lip 1.3-1.9 cm up) takes two stages:

    1. drag: the closed fingertips press on its floor at its centre and drag it by friction, until the open hand
       fits behind it (the cabinet stands 2.7-4.4 cm behind it). The drag only just holds (finger-plate friction
       1.0 against plate-table 0.95): whenever the plate slips `PUSH_LOST_M` back under the fingers the hand lifts
       `PUSH_RELIFT_M` and presses down on its centre afresh; and it has no force to spare for the cream cheese
       the plate must shove off its goal.
    2. straddle: the hand open, its closing line along the push, the rear finger's inner face against the lip
       behind (pushing it forward and down) and the front finger on the floor (holding the plate down: pushed
       from behind alone, the plate climbs onto the cheese, and fingers below the lip lift it). A new leg of the
       path is taken up afresh from just above the plate.
    The push ends (the hand opens and rises) with the plate's centre within `PUSH_DONE_M` of the goal, or once it
    has run past it: pushed by its rim the plate turns, and turned back to chase a goal behind it, it is flung.

    The hand's long side (the closing line, 21 cm) points along the push, so it stays within the plate's swept
    path; the path bends round each neighbour the plate would pass too close to.
    """

    def __init__(self, hand: Hand, task: ElegantTask, style: str):
        self.hand, self.task = hand, task
        sim = hand.sim
        points = collision_points(sim, task.manipulated)
        self.radius = _footprint_radius(points)
        self.bottom = points[:, 2].min()
        self.top = points[:, 2].max() + 0.10
        self.start = object_centre(sim, task.manipulated)
        goal = target_centre(sim.object_states_dict[task.target])
        if style == "off_centre":  # short push: to the region's corner on the way in
            goal = goal + np.append(self._short_push(sim, task.target, goal - self.start), 0.0)
        self.path = [*self._detours(self.start, goal), goal]
        self._leg_start = self.start  # where the path's current leg begins
        self._trail: list[np.ndarray] = []  # straddling: the object's centre (2-D) over the last steps
        self._steer = 0.0  # ... and the angle (rad) the push is steered off the way to the goal
        self.drag_heading = _heading(goal - self.start)
        self.obstacles = tuple(name for name in (*sim.objects_dict, *sim.fixtures_dict) if name != task.manipulated)

    @staticmethod
    def _short_push(sim: Any, target: str, push: np.ndarray) -> np.ndarray:
        """The off_centre style's offset (2-D) from the target's centre: `PUSH_OFF_CENTRE_M` along the diagonal of
        the (square) region that points back toward the push's start, where the region reaches farthest from its
        centre (so the object ends off-centre by more than the tolerance plus the push's stopping error, and still in
        the region). The push stops there on its way in: an over-push past the centre to the far corner had to move
        the plate across its own veer, and it ended outside the region in 25 of 50 init states (T-6)."""
        site = sim.object_sites_dict.get(target)
        axes = np.array(sim.sim.data.get_site_xmat(target))[:2, :2] if site is not None else np.eye(2)
        diagonals = [axes @ np.array([sx, sy]) / np.sqrt(2.0) for sx in (-1.0, 1.0) for sy in (-1.0, 1.0)]
        diagonal = min(diagonals, key=lambda d: float(np.dot(d, push[:2])))
        return diagonal / np.linalg.norm(diagonal) * PUSH_OFF_CENTRE_M

    def _detours(self, start: np.ndarray, goal: np.ndarray) -> list[np.ndarray]:
        """Via points that keep the pushed object `PUSH_CLEARANCE_M` clear of each neighbour on its way (the
        hand, 7 cm wide across the push, stays within the object's own width)."""
        sim, vias = self.hand.sim, []
        line = (goal - start)[:2]
        for name in self.task.neighbours:
            points = collision_points(sim, name)
            centre = object_centre(sim, name)
            reach = max(self.radius, PALM_HALF_WIDTH_M) + _footprint_radius(points) + PUSH_CLEARANCE_M
            along = float(np.clip(np.dot(centre[:2] - start[:2], line) / np.dot(line, line), 0.0, 1.0))
            closest = start[:2] + along * line
            away = closest - centre[:2]
            if 0.0 < along < 1.0 and np.linalg.norm(away) < reach:
                via = centre[:2] + away / np.linalg.norm(away) * reach
                vias.append(np.array([via[0], via[1], start[2]]))
        return vias

    def _direction(self) -> tuple[np.ndarray, float]:
        """Unit push direction (horizontal, 3-D) from the object's centre to the next way-point, and the distance
        left to it."""
        offset = (self.path[0] - object_centre(self.hand.sim, self.task.manipulated))[:2]
        distance = float(np.linalg.norm(offset))
        return np.append(offset / max(distance, 1e-9), 0.0), distance

    def _straddle_point(self, centre: np.ndarray, direction: np.ndarray) -> np.ndarray:
        """Where the open hand's grip point goes to straddle the rim behind the object's centre: the rear finger's
        inner face `PUSH_LIP_GAP_M` behind the object's rearmost point."""
        points = collision_points(self.hand.sim, self.task.manipulated)
        rear = float(np.max((points[:, :2] - centre[:2]) @ -direction[:2]))
        point = centre - direction * (rear + PUSH_LIP_GAP_M - OPEN_FINGER_INNER_M)
        point[2] = self.bottom + PUSH_STRADDLE_HEIGHT_M
        return point

    def _room_to_straddle(self, centre: np.ndarray, direction: np.ndarray) -> bool:
        """Whether the open hand fits behind the object: its palm `GRIP_CLEARANCE_M` clear of everything reaching
        above the palm's bottom, its rear finger `FINGER_WALL_CLEARANCE_M` clear of everything on the table."""
        sim, point = self.hand.sim, self._straddle_point(centre, direction)
        palm = _palm_clearance(sim, point, direction[:2], self.obstacles)
        finger = _rectangle_gap(point[:2], direction[:2], (-OPEN_FINGER_OUTER_M, -OPEN_FINGER_INNER_M),
                                (-FINGER_HALF_WIDTH_M, FINGER_HALF_WIDTH_M),
                                _geom_boxes(sim, self.obstacles, self.bottom + 0.003))
        return palm >= GRIP_CLEARANCE_M and finger >= FINGER_WALL_CLEARANCE_M

    def _advance(self, pressing: np.ndarray, direction: np.ndarray, remaining: float, yaw_error: float,
                 gripper: float, yaw_speed: float = 1.0, push: np.ndarray | None = None) -> np.ndarray:
        """Step `PUSH_STEP_M` on from where the hand is (down to `PUSH_MIN_STEP_M` before the goal), steered back
        onto the line through the object's centre; pops reached way-points and ends the push at the goal, or once
        the object has passed it (the goal behind it, seen along the leg's line from its previous way-point).
        `push`: the direction the hand moves along, where it is steered off `direction` (the way to the goal)."""
        final = len(self.path) == 1
        push = direction if push is None else push
        position = self.hand.position()
        off_line = (pressing - position) - np.dot(pressing - position, push) * push
        step = float(np.clip(remaining, PUSH_MIN_STEP_M, PUSH_STEP_M)) if final else PUSH_STEP_M
        action = self.hand.action(position + push * step + off_line, gripper, yaw_error, yaw_speed=yaw_speed)
        leg = (self.path[0] - self._leg_start)[:2]
        passed = float(np.dot(direction[:2], leg)) < 0.0
        if remaining < (PUSH_DONE_M if final else PUSH_VIA_M) or passed:
            if final:
                self._next("retreat" if gripper > 0 else "retreat_open")
            else:
                self._leg_start = self.path.pop(0)
        return action

    def act(self) -> np.ndarray:
        hand = self.hand
        centre = object_centre(hand.sim, self.task.manipulated)
        direction, remaining = self._direction()
        self.counter += 1
        if self.phase in ("above", "descend", "drag", "lift"):
            action = self._drag(centre, direction, remaining)
        elif self.phase in ("straddle_above", "straddle_descend", "straddle"):
            action = self._straddle(centre, direction, remaining)
        else:  # straight up out of the plate
            goal = hand.position().copy()
            goal[2] = self.top
            action = hand.action(goal, -1.0 if self.phase == "retreat_open" else 1.0, speed=0.5)
            if hand.distance(goal) < 0.02 or self.counter > 40:
                self.done = True
        return action

    def _drag(self, centre: np.ndarray, direction: np.ndarray, remaining: float) -> np.ndarray:
        hand = self.hand
        pressing = centre.copy()
        pressing[2] = self.bottom + PUSH_HEIGHT_M
        yaw_error = _wrap(hand.closing_yaw() - self.drag_heading, np.pi)
        if self.phase == "above":
            goal = pressing + np.array([0.0, 0.0, self.top - pressing[2]])
            action = hand.action(goal, 1.0, yaw_error)
            if (hand.distance(goal) < 0.01 and abs(yaw_error) < 0.05) or self.counter > 100:
                self._next("descend")
        elif self.phase == "descend":
            action = hand.action(pressing, 1.0, yaw_error, speed=0.5)
            if hand.distance(pressing) < 0.008 or self.counter > 60:
                self._next("drag")
        elif self.phase == "drag":
            action = self._advance(pressing, direction, remaining, yaw_error, 1.0)
            if self.phase != "drag":
                pass  # the drag itself reached the goal
            elif (np.linalg.norm((centre - self.start)[:2]) > PUSH_DRAG_M
                  and self._room_to_straddle(centre, direction)):
                self._next("straddle_above")
            elif np.linalg.norm((hand.position() - pressing)[:2]) > PUSH_LOST_M:
                self._next("lift")
        else:  # lift: just off the object and back over its centre, then press down again
            goal = pressing + np.array([0.0, 0.0, PUSH_RELIFT_M])
            action = hand.action(goal, 1.0, yaw_error)
            if np.linalg.norm((hand.position() - goal)[:2]) < 0.005 or self.counter > 15:
                self._next("descend")
        return action

    def _steered(self, centre: np.ndarray, direction: np.ndarray) -> np.ndarray:
        """The push direction turned by `_steer`, the angle integrated from how far the object's motion over the
        last `PUSH_STEER_WINDOW` steps veers from `direction` (pushed by its rim, T-6's plate turns and veers up to
        ~35 deg off the push, and ends 1 cm wide of its goal)."""
        self._trail.append(centre[:2].copy())
        if len(self._trail) > PUSH_STEER_WINDOW:
            moved = self._trail[-1] - self._trail[-1 - PUSH_STEER_WINDOW]
            if np.linalg.norm(moved) > PUSH_STEER_MIN_MOVE_M:
                veer = _wrap(_heading(moved) - _heading(direction))
                self._steer = float(np.clip(self._steer - PUSH_STEER_GAIN * veer, -PUSH_STEER_MAX, PUSH_STEER_MAX))
        c, s = np.cos(self._steer), np.sin(self._steer)
        return np.array([c * direction[0] - s * direction[1], s * direction[0] + c * direction[1], 0.0])

    def _straddle(self, centre: np.ndarray, direction: np.ndarray, remaining: float) -> np.ndarray:
        hand = self.hand
        if self.phase == "straddle":
            push = self._steered(centre, direction)
        else:
            push, self._trail, self._steer = direction, [], 0.0
        point = self._straddle_point(centre, push)
        yaw_error = _wrap(hand.closing_yaw() - _heading(push), np.pi)
        if self.phase == "straddle_above":  # open, turned along the push, just above the plate's lip (quick, so
            goal = point + np.array([0.0, 0.0, PUSH_STRADDLE_LIFT_M])  # that the plate is not taken as let go)
            action = hand.action(_brisk(hand, goal), -1.0, yaw_error, yaw_speed=PUSH_STRADDLE_TURN_SPEED)
            if (hand.distance(goal) < 0.008 and abs(yaw_error) < PUSH_STRADDLE_YAW_RAD) or self.counter > 80:
                self._next("straddle_descend")
        elif self.phase == "straddle_descend":
            action = hand.action(_brisk(hand, point), -1.0, yaw_error)
            if hand.distance(point) < 0.005 or self.counter > 60:
                self._next("straddle")
        else:
            legs = len(self.path)
            action = self._advance(point, direction, remaining, yaw_error, -1.0, yaw_speed=PUSH_STRADDLE_TURN_SPEED,
                                   push=push)
            if self.phase == "retreat_open":
                pass  # the push reached its goal
            elif len(self.path) < legs or float(np.dot(hand.position() - point, push)) > PUSH_OVER_LIP_M:
                self._next("straddle_above")  # a new leg, or the rear finger slipped over the lip: afresh
            elif self.counter > 250:
                self._next("retreat_open")
        return action


def _touches_before_taking(task: ElegantTask) -> bool:
    """Whether the collision style of a pick-and-place is the empty hand bumping the first neighbour before
    taking the object (`TouchNeighbour`) instead of the object carried through it: so for an upright object held
    by its top edge, which pivots in the fingers when it strikes something. Swept through T-5's mug, the book
    tilted up to 26 deg in the grip and missed its compartment (task success 54 % of 50 init states) or was let
    go askew and fell (T-4: 11, T-5: 17 of 50 also flagged a drop); carried through T-7's first yellow book it
    was also dropped and shelved off-centre (11 of 50)."""
    return _kind(task.manipulated) in EDGE_GRASPED_KINDS


class TouchNeighbour(Skill):
    """The collision style of a push, and of a pick-and-place of an edge-held book (`_touches_before_taking`):
    the closed hand comes down beside the first neighbour, a centimetre clear of it (on the pushed object's side;
    before a pick, on the side nearest the robot that leaves the palm clear of everything else), sweeps sideways
    into it until it touches, then rises (and before a pick goes back to where it started). Coming down on its
    centre misses a hollow neighbour: T-6's bowl."""

    def __init__(self, hand: Hand, task: ElegantTask):
        self.hand, self.neighbour = hand, task.neighbours[0]
        sim = hand.sim
        points = collision_points(sim, self.neighbour)
        centre = object_centre(sim, self.neighbour)
        reach = _footprint_radius(points) + PALM_HALF_WIDTH_M + 0.01
        height = (points[:, 2].max() + points[:, 2].min()) / 2.0
        if task.holder is None:
            beside = _beside(sim, self.neighbour, task.manipulated, reach)
        else:  # the side nearest the robot (its base is at -x) where the palm comes down `GRIP_CLEARANCE_M` clear
            # of everything else (the book stands beside T-5's mug; from the far side the stretched arm was slow to
            # come back), or the clearest
            closing = np.array([np.cos(hand.closing_yaw()), np.sin(hand.closing_yaw())])
            others = (task.manipulated, task.holder) + tuple(task.neighbours[1:])
            sides = sorted((centre[:2] + reach * np.array([np.cos(a), np.sin(a)])
                            for a in np.radians(np.arange(0, 360, 30))), key=lambda side: side[0])
            clearance = [_palm_clearance(sim, np.append(side, height), closing, others) for side in sides]
            clear = [side for side, gap in zip(sides, clearance, strict=True) if gap >= GRIP_CLEARANCE_M]
            beside = clear[0] if clear else sides[int(np.argmax(clearance))]
        self.beside = np.array([beside[0], beside[1], height])
        self.into = np.array([centre[0], centre[1], height])
        self.top = points[:, 2].max() + 0.03  # (quick: the push after it needs ~240 of T-6's 300 steps)
        # before a pick the hand goes back where it started: taken from elsewhere (the arm otherwise bent), T-5's
        # book hung 4 deg tilted in the fingers instead of 2 and wedged on the compartment's wall
        self.start = hand.position() if task.holder is not None else None
        # held throughout: struck by the neighbour, the hand turned and tipped a few degrees, and the book taken
        # after the touch hung askew in the fingers
        self.orientation = hand.orientation()

    def act(self) -> np.ndarray:
        hand, sim = self.hand, self.hand.sim
        self.counter += 1
        above = np.array([self.beside[0], self.beside[1], max(self.top, hand.position()[2])])
        if self.phase == "above":
            action = hand.action(above, 1.0, orientation=self.orientation)
            if hand.distance(above) < 0.02 or self.counter > 100:
                self._next("down")
        elif self.phase == "down":
            action = hand.action(self.beside, 1.0, orientation=self.orientation)
            if hand.distance(self.beside) < 0.015 or self.counter > 40:
                self._next("sweep")
        elif self.phase == "sweep":
            action = hand.action(self.into, 1.0, speed=0.3, orientation=self.orientation)
            if touches_robot(contacts_of(sim, self.neighbour)) or self.counter > 40:
                self._next("up")
        elif self.phase == "up":
            action = hand.action(above, 1.0, orientation=self.orientation)
            if hand.distance(above) < 0.02 or self.counter > 40:
                if self.start is None:
                    self.done = True
                else:
                    self._next("back")
        else:  # back: straight from above the neighbour to where the hand started
            action = hand.action(self.start, 1.0, orientation=self.orientation)
            if hand.distance(self.start) < 0.01 or self.counter > 80:
                self.done = True
        return action


@dataclass
class ScriptedDemonstrator:
    """Produces one action per step for any LIBERO-Elegant task, in one quality style.

    Args:
        env: the `LiberoElegantEnv`, reset (its `elegant_task` and goal decide the skills).
        style: one of `styles_for(env.elegant_task)`.
        noise: standard deviation of Gaussian noise added to the translation actions.
        rng: random generator for the noise.
        noise_hold: steps each noise draw is held (1: independent per step; the base's chunk length: a drift
            like a learned policy's, whose errors persist over the chunk it executes).
    """

    env: Any
    style: str = "elegant"
    noise: float = 0.0
    rng: np.random.Generator = field(default_factory=lambda: np.random.default_rng(0))
    noise_hold: int = 1

    def __post_init__(self) -> None:
        task = self.env.elegant_task
        valid = styles_for(task)
        if self.style not in valid:
            reason = UNSHOWABLE_STYLES.get(task.name, {}).get(self.style, "")
            raise ValueError(f"style {self.style!r} is not one the demonstrator shows on {task.name}"
                             f"{f' ({reason})' if reason else ''}; valid: {', '.join(valid)}")
        self.hand = Hand(self.env, self.noise, self.rng, self.noise_hold)
        self.skills = self._plan(task)

    def _plan(self, task: ElegantTask) -> list[Skill]:
        """The skills the task's goal asks for, in order."""
        self.env._ensure_env()
        skills: list[Skill] = [TurnKnob(self.hand, state[1]) for state in self.env._goal_states
                               if state[0].lower() == "turnon"]
        if task.holder is None:
            if self.style == "collision":
                skills.append(TouchNeighbour(self.hand, task))
            skills.append(Push(self.hand, task, self.style))
        else:
            placement = ShelveFlat if task.lies_flat else PickAndPlace
            if self.style == "collision" and _touches_before_taking(task):
                skills += [TouchNeighbour(self.hand, task), placement(self.hand, task, "elegant")]
            else:
                skills.append(placement(self.hand, task, self.style))
        return skills

    @property
    def phase(self) -> str:
        """Name of the current stage (skill and phase), for logs and tests."""
        for skill in self.skills:
            if not skill.done:
                return f"{type(skill).__name__}.{getattr(skill, 'phase', '')}"
        return "done"

    def act(self) -> np.ndarray:
        """The action to execute this step (with the translation noise)."""
        for skill in self.skills:
            if not skill.done:
                return skill.act()
        return self.hand.action(self.hand.position(), -1.0 if self.env.elegant_task.holder else 1.0)

    @property
    def clean_action(self) -> np.ndarray:
        """The last `act()`'s action without its noise: what the demonstrator meant from the state the noise led
        to, the label of DART-style corrective demonstrations (Laskey et al. 2017, arXiv:1703.09327)."""
        return self.hand.clean_action
