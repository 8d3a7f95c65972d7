"""Task presets: the implicit task constraints (ITC) and criteria shown while labelling an episode.

An annotator judges elegance against the task's unwritten rules (release the carrot inside the basket, do
not bump the shelf). A preset names them per task so every annotator applies the same rules: the ITC text is
shown next to the video, and the criteria list is what a segment is labelled with. Two presets ship: the
paper's real SO-100 suite (6 tasks) and the 8 LIBERO-Elegant tasks (their ITC text is generated from the
env's own task table and tolerances, so it says exactly what the simulator checks).

Episodes are matched to a preset task by their language instruction: LIBERO instructions exactly, recorded
instructions by keywords (every keyword must appear, case-insensitive), since people phrase
`--dataset.single_task` freely.
"""

from __future__ import annotations

from dataclasses import dataclass

from lerobot_jiti.envs.libero_elegant import tasks, tolerances

#: The paper's four elegance criteria and what each asks of the motion.
CRITERIA: dict[str, str] = {
    "task_sequence": "grasp, carry and release in order: no drop, no premature or early release",
    "target_pose": "the object ends precisely on / in its target, centred",
    "pose_alignment": "the object ends upright / aligned, not tipped or turned",
    "collision_free": "nothing else is bumped, pushed or touched",
}


@dataclass(frozen=True)
class TaskPreset:
    """What an annotator sees for one task.

    Attributes:
        title: short name shown in the episode list.
        instruction: the canonical language instruction.
        keywords: lower-case words that must all appear in an episode's task text for it to match; empty
            means the instruction must match exactly.
        itc: the implicit task constraints, in plain words.
        criteria: the criteria that apply, the most relevant first (the default for a new segment).
    """

    title: str
    instruction: str
    keywords: tuple[str, ...]
    itc: str
    criteria: tuple[str, ...]

    def matches(self, task_text: str) -> bool:
        text = " ".join(task_text.lower().split())
        if self.keywords:
            return all(word in text for word in self.keywords)
        return text == " ".join(self.instruction.lower().split())

    def to_json(self) -> dict:
        return {
            "title": self.title,
            "instruction": self.instruction,
            "itc": self.itc,
            "criteria": [{"name": name, "description": CRITERIA[name]} for name in self.criteria],
        }


@dataclass(frozen=True)
class Preset:
    name: str
    description: str
    tasks: tuple[TaskPreset, ...]

    def match(self, task_text: str) -> TaskPreset | None:
        return next((task for task in self.tasks if task.matches(task_text)), None)


#: Shown for episodes no preset task matches: all criteria, a generic reminder.
GENERIC_TASK = TaskPreset(
    title="(no preset)",
    instruction="",
    keywords=(),
    itc="No preset for this task. Mark as elegant the window where the motion meets the task's implicit "
    "constraints (gentle release onto the target, centred, aligned, nothing bumped); mark a violation where "
    "one of them fails, with its criterion.",
    criteria=tuple(CRITERIA),
)

_ALL = ("task_sequence", "target_pose", "pose_alignment", "collision_free")


def _stacking(top: str, bottom: str) -> TaskPreset:
    """The paper's two block-stacking tasks differ only by colours."""
    return TaskPreset(
        f"stack {top} on {bottom}", f"Stack the {top} block on the {bottom} block", (top, bottom),
        f"The {top} block ends centred on the {bottom} block, faces aligned with it (not rotated), released once "
        f"resting on it; the {bottom} block does not move.",
        ("pose_alignment", "target_pose", "task_sequence", "collision_free"),
    )

SO100_REAL = Preset(
    "so100_real",
    "The paper's real-world suite: SO-100 arm, SmolVLA, 30 Hz.",
    (
        TaskPreset("carrot in basket", "Put the carrot in the basket", ("carrot", "basket"),
                   "Lower the carrot into the basket before opening the gripper (no drop from above the rim); it "
                   "lies fully inside, on the basket's bottom; the basket is not dragged or tipped.", _ALL),
        TaskPreset("corn on plate", "Put the corn on the plate", ("corn", "plate"),
                   "Place the corn on the plate, released just above it; it lies within the plate's rim, not "
                   "hanging over the edge; the plate does not slide.",
                   ("target_pose", "task_sequence", "collision_free", "pose_alignment")),
        _stacking("red", "green"),
        _stacking("blue", "yellow"),
        TaskPreset("bowl centred on plate", "Put the bowl in the centre of the plate", ("bowl", "plate"),
                   "The bowl ends in the middle of the plate (not touching its rim), upright, set down gently; "
                   "the plate is not pushed.", ("target_pose", "pose_alignment", "task_sequence", "collision_free")),
        TaskPreset("close top drawer", "Close the top drawer", ("close", "drawer"),
                   "Push the top drawer fully shut with a controlled motion (no slam, no bounce back open); the "
                   "cabinet does not move and the other drawers stay as they were.",
                   ("collision_free", "target_pose", "task_sequence")),
    ),
)


def _name(obj: str | None) -> str:
    """A LIBERO object/region name in words: `basket_1_contain_region` -> `basket`."""
    if obj is None:
        return ""
    words = [w for w in obj.split("_") if not w.isdigit() and w not in ("region", "contain", "main", "table")]
    return " ".join(words)


def libero_itc_text(task: tasks.ElegantTask) -> str:
    """The ITC of one LIBERO-Elegant task, in words, with the env's tolerances."""
    obj = _name(task.manipulated)
    parts = []
    if task.holder:
        parts.append(
            f"Release the {obj} only onto the {_name(task.holder)}, never dropped "
            f"(no free fall over {tolerances.DROP_HEIGHT_TOLERANCE_M * 100:g} cm, i.e. no impact faster than "
            f"{tolerances.DROP_SPEED_TOLERANCE_MPS:.2f} m/s)."
        )
    if task.rests_in:
        parts.append(f"It rests on the bottom of the {_name(task.rests_in)}, touching nothing else.")
    parts.append(
        f"Its centre ends within {tolerances.PRECISE_PLACEMENT_TOLERANCE_M * 100:g} cm of the "
        f"{_name(task.target)}'s centre, tipped at most {tolerances.TILT_TOLERANCE_DEG:g} deg"
        + ("." if tasks.is_turn_symmetric(task.manipulated)
           else f" and turned at most {tolerances.TURN_TOLERANCE_DEG:g} deg from how it stood.")
    )
    if task.neighbours:
        names = ", ".join(_name(n) for n in task.neighbours)
        parts.append(
            f"Never touch or move ({tolerances.NEIGHBOUR_DISPLACEMENT_TOLERANCE_M * 100:g} cm) the {names}."
        )
    return " ".join(parts)


LIBERO_ELEGANT = Preset(
    "libero_elegant",
    "The 8 LIBERO-Elegant tasks (and the generalization split), with the simulator's own ITC checks.",
    tuple(
        TaskPreset(f"{task.name}: {task.instruction}", task.instruction, (), libero_itc_text(task), _ALL)
        for task in tasks.TASKS.values()
    ),
)

#: Ties under `auto` go to the first: LIBERO instructions match exactly, the real suite only by keywords.
PRESETS: dict[str, Preset] = {preset.name: preset for preset in (LIBERO_ELEGANT, SO100_REAL)}
PRESET_CHOICES = ("auto", "none", *PRESETS)


def choose_preset(name: str, task_texts: list[str]) -> Preset | None:
    """The preset to use: by name, none, or `auto` (the one matching most of the dataset's tasks, if any)."""
    if name == "none":
        return None
    if name != "auto":
        if name not in PRESETS:
            raise ValueError(f"unknown preset {name!r}; choose one of {list(PRESET_CHOICES)}")
        return PRESETS[name]
    counts = {p.name: sum(p.match(text) is not None for text in task_texts) for p in PRESETS.values()}
    best = max(counts, key=counts.get)
    return PRESETS[best] if counts[best] else None


def episode_title(preset: Preset | None, task_text: str) -> str:
    """What lists and plots call an episode: its preset task's title, else its own instruction."""
    match = preset.match(task_text) if preset else None
    return match.title if match else task_text


def task_preset(preset: Preset | None, task_text: str) -> TaskPreset:
    """The preset task for an episode's instruction (the generic one when nothing matches)."""
    return (preset.match(task_text) if preset else None) or GENERIC_TASK
