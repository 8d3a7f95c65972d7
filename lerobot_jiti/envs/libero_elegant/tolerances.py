"""The tolerances of LIBERO-Elegant's implicit task constraints: one source of truth, with physical meanings.

Every threshold the monitors and predicates use is a named constant here, and `TOLERANCES` describes each one
(which criterion, what is measured, what the number means physically). The README's tolerance table is rendered
from `TOLERANCES` by `tolerance_table()`; a test keeps the two equal. Print it with

    python -m lerobot_jiti.envs.libero_elegant.tolerances
"""

from __future__ import annotations

import math
from dataclasses import dataclass

#: Gravity (m/s^2) of LIBERO's MuJoCo scenes, used to turn a free-fall height into an impact speed.
GRAVITY_MPS2 = 9.81

# --- task sequence integrity ----------------------------------------------------------------------------
#: Free fall (m) the manipulated object may make when it leaves the robot: a placement is set down, not dropped.
DROP_HEIGHT_TOLERANCE_M = 0.03
#: The impact speed (m/s) of that free fall, sqrt(2 g h): the drop check compares the object's fastest downward
#: speed while free of the robot, sampled at every physics sub-step (2 ms), with it.
DROP_SPEED_TOLERANCE_MPS = math.sqrt(2.0 * GRAVITY_MPS2 * DROP_HEIGHT_TOLERANCE_M)
#: Control steps without a two-finger grasp before a release counts (grasp detection flickers while carrying).
RELEASE_CONFIRM_STEPS = 3

# --- target pose accuracy -------------------------------------------------------------------------------
#: Horizontal distance (m) between the object's centre of mass and its target's centre (IsPreciselyOn).
PRECISE_PLACEMENT_TOLERANCE_M = 0.03

# --- pose alignment -------------------------------------------------------------------------------------
#: Angle (deg) between the object's initial up direction, carried along with it, and world up (tipped over).
TILT_TOLERANCE_DEG = 20.0
#: Rotation (deg) about the vertical since the start of the episode (turned), for objects that are not
#: rotationally symmetric about their up axis (`tasks.TURN_SYMMETRIC_OBJECTS` are exempt).
TURN_TOLERANCE_DEG = 30.0

# --- collision-free execution ---------------------------------------------------------------------------
#: Displacement (m) of a neighbour from its start position (PositionUnchanged), at any time.
NEIGHBOUR_DISPLACEMENT_TOLERANCE_M = 0.02
#: Displacement (m) of a movable holder (basket, tray, plate, caddy) from its start position, at any time.
HOLDER_DISPLACEMENT_TOLERANCE_M = 0.03

# --- settling: when task success may be judged ----------------------------------------------------------
#: Window (control steps, 20 Hz) over which every movable object must stay still before the scene counts as
#: settled.
SETTLE_WINDOW_STEPS = 10
#: Most any movable object may move (m) within that window (catches slow sliding).
SETTLE_DRIFT_M = 0.002
#: Most any movable object may rotate (deg) within that window (catches a book slowly tipping over).
SETTLE_ROTATION_DEG = 0.5
#: Instantaneous linear speed (m/s) under which an object is at rest.
SETTLE_SPEED_MPS = 0.02
#: Instantaneous angular speed (deg/s) under which an object is at rest.
SETTLE_ANGULAR_SPEED_DPS = 5.0
#: Control steps the task's goal, the settled scene and the elegance verdict must stay unchanged before the
#: episode is judged (the verdict reported is the one at the end of this hold).
HOLD_STEPS = 10


@dataclass(frozen=True)
class Tolerance:
    """One documented threshold: its constant, value, unit, the criterion it serves, the check, its meaning."""

    constant: str
    value: float
    unit: str
    criterion: str
    check: str
    meaning: str

    @property
    def shown_value(self) -> str:
        if self.unit == "m":
            return f"{self.value * 1000:g} mm" if self.value < 0.01 else f"{self.value * 100:g} cm"
        if self.unit == "m/s":
            return f"{self.value:.3g} m/s"
        return f"{self.value:g} {self.unit}"


TOLERANCES: tuple[Tolerance, ...] = (
    Tolerance("DROP_SPEED_TOLERANCE_MPS", DROP_SPEED_TOLERANCE_MPS, "m/s", "task sequence integrity", "drop",
              f"impact speed of a {DROP_HEIGHT_TOLERANCE_M * 100:g} cm free fall; the object's fastest downward "
              "speed while it touches no robot part, sampled every 2 ms physics sub-step, from the first step on "
              "(grasped before or not)"),
    Tolerance("RELEASE_CONFIRM_STEPS", RELEASE_CONFIRM_STEPS, "steps", "task sequence integrity",
              "premature_release", "after a grasp ends and no robot part touches the object any more, it must touch its "
              f"holder within {RELEASE_CONFIRM_STEPS / 20 * 1000:g} ms (released onto it, not above or beside it)"),
    Tolerance("PRECISE_PLACEMENT_TOLERANCE_M", PRECISE_PLACEMENT_TOLERANCE_M, "m", "target pose accuracy",
              "ispreciselyon", "horizontal distance from the object's centre of mass to the target's centre (a "
              "region's centre, or an object's centre of mass)"),
    Tolerance("TILT_TOLERANCE_DEG", TILT_TOLERANCE_DEG, "deg", "pose alignment", "isorientationaligned (tilt)",
              "angle between world up and the object's initial up direction carried along with it (tipped, "
              "leaning, lying on its side); for T-7's book, which must lie flat (standing, it is as tall as the "
              "shelf's compartment is high), between world up and its thinnest side"),
    Tolerance("TURN_TOLERANCE_DEG", TURN_TOLERANCE_DEG, "deg", "pose alignment", "isorientationaligned (turn)",
              "rotation about the vertical since the start (twist of the swing-twist decomposition); for the "
              "caddy's books (T-4, T-5) against the compartment's walls instead, either way round (T-7's book: "
              "its long side against either of the shelf's walls); not checked "
              "for bowls, plates and cans, which look the same turned"),
    Tolerance("NEIGHBOUR_DISPLACEMENT_TOLERANCE_M", NEIGHBOUR_DISPLACEMENT_TOLERANCE_M, "m",
              "collision-free execution", "neighbour_displaced / positionunchanged",
              "distance of any neighbour from its start position, at any step; the robot must not touch a "
              "neighbour at all"),
    Tolerance("HOLDER_DISPLACEMENT_TOLERANCE_M", HOLDER_DISPLACEMENT_TOLERANCE_M, "m", "collision-free execution",
              "holder_displaced", "distance of a movable holder (basket, tray, plate) from its start "
              "position, at any step (touching it while placing is allowed)"),
    Tolerance("SETTLE_DRIFT_M", SETTLE_DRIFT_M, "m", "(when success is judged)", "settled",
              f"most any movable object of the scene may move over the last {SETTLE_WINDOW_STEPS} steps "
              f"({SETTLE_WINDOW_STEPS / 20:g} s); with speed under {SETTLE_SPEED_MPS * 100:g} cm/s"),
    Tolerance("SETTLE_ROTATION_DEG", SETTLE_ROTATION_DEG, "deg", "(when success is judged)", "settled",
              f"most any movable object may rotate over those {SETTLE_WINDOW_STEPS} steps (slow tipping or "
              f"creeping); with angular speed under {SETTLE_ANGULAR_SPEED_DPS:g} deg/s"),
    Tolerance("HOLD_STEPS", HOLD_STEPS, "steps", "(when success is judged)", "hold",
              f"the goal, the settled scene and the verdict must hold unchanged for {HOLD_STEPS / 20:g} s more; "
              "the verdict at its end is reported"),
)


def tolerance_table() -> str:
    """The README's tolerance table (Markdown), rendered from `TOLERANCES`."""
    lines = ["| criterion | check | tolerance | physical meaning |", "| --- | --- | --- | --- |"]
    lines += [f"| {t.criterion} | `{t.check}` | {t.shown_value} | {t.meaning} |" for t in TOLERANCES]
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    print(tolerance_table(), end="")
