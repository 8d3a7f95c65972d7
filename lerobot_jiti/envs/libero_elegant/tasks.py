"""The LIBERO-Elegant tasks (the paper's table) and suites, as data; and their extended BDDL goal files.

Each task is an original LIBERO task (same scene, same 50 init states) whose goal gains the implicit task
constraints of `constraints.py`. The extended BDDL files in `bddl/` are generated from LIBERO's originals by
`extended_bddl()` (a test keeps the shipped files equal to the generator's output).
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

BDDL_DIR = Path(__file__).parent / "bddl"
#: Observation sizes of the state-only type: the 8-D robot state (eef position, axis-angle, gripper) and the
#: environment state: manipulated object pose 7, its target centre 3, up to MAX_NEIGHBOURS neighbour poses 7,
#: then the hand-to-object offset 3 (object minus end effector) and the object-to-target offset 3 (target centre
#: minus object). The offsets repeat what the absolute positions imply, because the skill is relative: a policy
#: fed only absolute positions must learn those subtractions to millimetre precision (the measured
#: 36 000-update diffusion base never did, see docs/results.md).
STATE_DIM = 8
MAX_NEIGHBOURS = 5
POSE_DIM = 7  # position 3, quaternion 4
OBJECT_POSITION_SLICE = slice(0, 3)
OBJECT_QUAT_SLICE = slice(3, POSE_DIM)
TARGET_CENTRE_SLICE = slice(POSE_DIM, POSE_DIM + 3)
POSES_DIM = TARGET_CENTRE_SLICE.stop + POSE_DIM * MAX_NEIGHBOURS  # the absolute part: object, target, neighbours
HAND_TO_OBJECT_SLICE = slice(POSES_DIM, POSES_DIM + 3)
OBJECT_TO_TARGET_SLICE = slice(HAND_TO_OBJECT_SLICE.stop, HAND_TO_OBJECT_SLICE.stop + 3)
ENV_STATE_DIM = OBJECT_TO_TARGET_SLICE.stop


def neighbour_position_slice(index: int) -> slice:
    """Where neighbour `index`'s position sits in the environment state (its quaternion follows)."""
    start = TARGET_CENTRE_SLICE.stop + POSE_DIM * index
    return slice(start, start + 3)


def neighbour_quat_slice(index: int) -> slice:
    """Where neighbour `index`'s quaternion sits in the environment state."""
    start = neighbour_position_slice(index).stop
    return slice(start, start + 4)
#: Object kinds that look the same turned about their up axis (bowls, plates, cans): IsOrientationAligned checks
#: only their tilt, not their turn.
TURN_SYMMETRIC_OBJECTS = ("akita_black_bowl", "plate", "alphabet_soup", "tomato_sauce")


def is_turn_symmetric(object_name: str) -> bool:
    """Whether a LIBERO object instance (`plate_1`) is of a kind in `TURN_SYMMETRIC_OBJECTS`."""
    return object_name.rsplit("_", 1)[0] in TURN_SYMMETRIC_OBJECTS


@dataclass(frozen=True)
class ElegantTask:
    """One LIBERO-Elegant task.

    Attributes:
        name: short id, e.g. "T-0".
        suite: the LIBERO suite of the original task.
        index: the task's index in that suite.
        instruction: the task's language instruction (LIBERO's, verbatim).
        manipulated: the object the task moves.
        holder: what the object must be released onto (None for pushing tasks). A movable holder (basket, tray,
            plate) must not be shoved (`holder_displaced`) but may be touched while placing; a fixture holder
            (stove, caddy, shelf) cannot move.
        target: the object or region it must end precisely on (IsPreciselyOn).
        rests_in: container whose bottom the object must rest on (IsOnBottomOf), if any.
        neighbours: movable objects that must stay where they are (PositionUnchanged, no robot contact).
        max_steps: episode length (LeRobot's per-suite limits).
        turn_with_target: measure the object's turn against its target region's axes (its body x axis along the
            region's x axis, either way round; along either wall of a square region) instead of against its own
            start: the books of T-4 / T-5 start turned 90-135 deg from the caddy's compartments and must be turned
            to fit them.
        inside_by_centre: judge LIBERO's `In` goal on the object's centre of mass (`IsInside`) instead of its
            body origin. Needed for T-4: an upright book resting on the floor of the caddy's back compartment has
            its origin (at the book's bottom edge) 3.5 mm below that region's lower bound, so LIBERO's own `In`
            can never hold there.
        lies_flat: the object ends lying on its broadest face, so IsOrientationAligned measures the tilt of its
            thinnest side from vertical and its turn against the holder's walls (along either): T-7's book stands
            13.5 cm tall and the shelf's top compartment is 13.5 cm high (plank top 0.958 m, ceiling 1.093 m), so it cannot go in standing, not even leaning at the 20 deg tilt tolerance (13.7 cm).
    """

    name: str
    suite: str
    index: int
    instruction: str
    manipulated: str
    holder: str | None
    target: str
    rests_in: str | None
    neighbours: tuple[str, ...]
    max_steps: int
    turn_with_target: bool = False
    inside_by_centre: bool = False
    lies_flat: bool = False

    @property
    def bddl_file(self) -> Path:
        return BDDL_DIR / f"{self.suite}_{self.index}_elegant.bddl"

    @property
    def itc_goal(self) -> list[tuple[str, ...]]:
        """The ITC predicates appended to the task's goal."""
        goal: list[tuple[str, ...]] = []
        if self.rests_in:
            goal.append(("IsOnBottomOf", self.manipulated, self.rests_in))
        goal.append(("IsPreciselyOn", self.manipulated, self.target))
        goal.append(("IsOrientationAligned", self.manipulated))
        goal.extend(("PositionUnchanged", name) for name in self.neighbours)
        return goal


def _object_task(index: int, name: str, instruction: str, obj: str, neighbours: tuple[str, ...]) -> ElegantTask:
    return ElegantTask(
        name, "libero_object", index, instruction, obj, "basket_1", "basket_1_contain_region", "basket_1",
        neighbours, 280,
    )


TASKS: dict[str, ElegantTask] = {
    task.name: task
    for task in (
        _object_task(4, "T-0", "pick up the ketchup and place it in the basket", "ketchup_1",
                     ("bbq_sauce_1", "salad_dressing_1", "alphabet_soup_1", "cream_cheese_1", "milk_1")),
        ElegantTask("T-1", "libero_90", 57, "pick up the cream cheese and put it in the tray", "cream_cheese_1",
                    "wooden_tray_1", "wooden_tray_1_contain_region", "wooden_tray_1",
                    # (ketchup_1 is not a neighbour: LIBERO's init states leave it falling off the table)
                    ("alphabet_soup_1", "tomato_sauce_1", "butter_1"), 400),
        ElegantTask("T-2", "libero_goal", 8, "put the bowl on the plate", "akita_black_bowl_1", "plate_1",
                    "plate_1", None, ("cream_cheese_1", "wine_bottle_1"), 300),
        ElegantTask("T-3", "libero_90", 21, "turn on the stove and put the frying pan on it",
                    "chefmate_8_frypan_1", "flat_stove_1", "flat_stove_1_cook_region", None, ("moka_pot_1",), 400),
        ElegantTask("T-4", "libero_10", 5, "pick up the book and place it in the back compartment of the caddy",
                    "black_book_1", "desk_caddy_1", "desk_caddy_1_back_contain_region", "desk_caddy_1",
                    ("white_yellow_mug_1",), 520, turn_with_target=True, inside_by_centre=True),
        ElegantTask("T-5", "libero_90", 75, "pick up the book and place it in the right compartment of the caddy",
                    "black_book_1", "desk_caddy_1", "desk_caddy_1_right_contain_region", "desk_caddy_1",
                    ("white_yellow_mug_1",), 400, turn_with_target=True),
        ElegantTask("T-6", "libero_goal", 5, "push the plate to the front of the stove", "plate_1", None,
                    "main_table_stove_front_region", None,
                    # (cream_cheese_1 is not a neighbour: it stands in the plate's goal footprint; a plate centred
                    # within 3 cm of the region's centre overlaps the cheese's start place by 3-5 cm, so the
                    # plate must push it)
                    ("akita_black_bowl_1", "wine_bottle_1"), 300),
        ElegantTask("T-7", "libero_90", 86, "pick up the book in the middle and place it on the cabinet shelf",
                    "black_book_1", "wooden_two_layer_shelf_1", "wooden_two_layer_shelf_1_top_region",
                    "wooden_two_layer_shelf_1", ("yellow_book_1", "yellow_book_2"), 400, lies_flat=True),
        # generalization split (libero_object): critic trained on the seen objects, tested on the unseen ones
        _object_task(0, "G-alphabet_soup", "pick up the alphabet soup and place it in the basket", "alphabet_soup_1",
                     ("salad_dressing_1", "cream_cheese_1", "milk_1", "tomato_sauce_1", "butter_1")),
        _object_task(7, "G-milk", "pick up the milk and place it in the basket", "milk_1",
                     ("cream_cheese_1", "tomato_sauce_1", "butter_1", "orange_juice_1", "chocolate_pudding_1")),
        _object_task(2, "G-salad_dressing", "pick up the salad dressing and place it in the basket",
                     "salad_dressing_1",
                     ("ketchup_1", "alphabet_soup_1", "cream_cheese_1", "milk_1", "tomato_sauce_1")),
        _object_task(3, "G-bbq_sauce", "pick up the bbq sauce and place it in the basket", "bbq_sauce_1",
                     ("chocolate_pudding_1", "ketchup_1", "salad_dressing_1", "alphabet_soup_1", "cream_cheese_1")),
        _object_task(5, "G-tomato_sauce", "pick up the tomato sauce and place it in the basket", "tomato_sauce_1",
                     ("milk_1", "butter_1", "orange_juice_1", "chocolate_pudding_1", "bbq_sauce_1")),
        _object_task(9, "G-orange_juice", "pick up the orange juice and place it in the basket", "orange_juice_1",
                     ("butter_1", "chocolate_pudding_1", "bbq_sauce_1", "ketchup_1", "salad_dressing_1")),
    )
}

#: `--env.task` values: suite name -> the task names it runs, indexed by `--env.task_ids`.
SUITES: dict[str, tuple[str, ...]] = {
    "libero_elegant": ("T-0", "T-1", "T-2", "T-3", "T-4", "T-5", "T-6", "T-7"),
    "libero_elegant_seen": ("G-milk", "T-0", "G-alphabet_soup"),
    "libero_elegant_unseen": ("G-salad_dressing", "G-bbq_sauce", "G-tomato_sauce", "G-orange_juice"),
}


def get_task(name: str) -> ElegantTask:
    """The task called `name`, refusing unknown names with the valid ones."""
    if name not in TASKS:
        raise ValueError(f"unknown LIBERO-Elegant task {name!r}; valid tasks: {', '.join(TASKS)}")
    return TASKS[name]


def suite_tasks(suite: str, task_ids: list[int] | None) -> list[tuple[int, ElegantTask]]:
    """(task id, task) pairs of a suite, refusing unknown suites and ids with the valid choices."""
    if suite not in SUITES:
        raise ValueError(f"unknown LIBERO-Elegant suite --env.task={suite!r}; valid: {', '.join(SUITES)}")
    names = SUITES[suite]
    valid = {i: f"{i}={name}" for i, name in enumerate(names)}
    ids = list(range(len(names))) if task_ids is None else list(task_ids)
    unknown = [i for i in ids if i not in valid]
    if unknown:
        raise ValueError(
            f"unknown task id(s) {unknown} for --env.task={suite}; valid --env.task_ids: {', '.join(valid.values())}"
        )
    return [(i, TASKS[names[i]]) for i in ids]


def original_bddl(task: ElegantTask) -> Path:
    """LIBERO's own BDDL file of the task."""
    from libero.libero import benchmark, get_libero_path

    libero_task = benchmark.get_benchmark_dict()[task.suite]().get_task(task.index)
    if libero_task.language != task.instruction:
        raise RuntimeError(f"{task.name}: LIBERO task {task.suite}[{task.index}] is {libero_task.language!r}")
    return Path(get_libero_path("bddl_files")) / libero_task.problem_folder / libero_task.bddl_file


def _closing_paren(text: str, opening: int) -> int:
    """Index of the parenthesis closing the one at `opening`."""
    depth = 0
    for i in range(opening, len(text)):
        depth += {"(": 1, ")": -1}.get(text[i], 0)
        if depth == 0:
            return i
    raise ValueError("unbalanced parentheses in BDDL")


def extended_bddl(original: str, task: ElegantTask) -> str:
    """The original BDDL text with the task's ITC predicates appended inside its (:goal (And ...)) (and, for
    `inside_by_centre` tasks, the object's `In` goal judged by `IsInside`)."""
    if task.inside_by_centre:
        goal_in = f"(In {task.manipulated} "
        if original.count(goal_in) != 1:
            raise ValueError(f"{task.name}: expected one {goal_in}...) goal in the original BDDL")
        original = original.replace(goal_in, f"(IsInside {task.manipulated} ")
    match = re.search(r"\(:goal\s*\(And", original)
    if match is None:
        raise ValueError(f"{task.name}: no (:goal (And ...)) in the original BDDL")
    and_start = original.index("(And", match.start())
    and_end = _closing_paren(original, and_start)
    extra = "".join(f" ({' '.join(predicate)})" for predicate in task.itc_goal)
    return original[:and_end] + extra + original[and_end:]


def write_bddl_files() -> list[Path]:
    """(Re)generate the shipped extended BDDL files from LIBERO's originals."""
    BDDL_DIR.mkdir(exist_ok=True)
    written = []
    for task in TASKS.values():
        task.bddl_file.write_text(extended_bddl(original_bddl(task).read_text(), task))
        written.append(task.bddl_file)
    return written


if __name__ == "__main__":
    from lerobot_jiti.envs.libero_elegant.setup import ensure_libero

    ensure_libero()
    for path in write_bddl_files():
        print(path)
