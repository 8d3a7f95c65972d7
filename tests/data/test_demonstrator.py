"""The scripted demonstrator on the benchmark's tasks: `lerobot-jiti-collect --styles` per task, and the
`lerobot-jiti-demo-check` table (its arithmetic, its refusals, and one real run)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from lerobot_jiti.data.collect import main as collect_main
from lerobot_jiti.data.demo_check import STYLE_CRITERION, markdown_table, summarise
from lerobot_jiti.data.demo_check import main as demo_check_main
from tests.cli_calls import call_main

BIN = Path(sys.executable).parent


def run(command: list[str], check: bool = True) -> subprocess.CompletedProcess:
    result = subprocess.run(command, capture_output=True, text=True, env={**os.environ, "HF_HUB_OFFLINE": "1"},
                            timeout=900)
    if check:
        assert result.returncode == 0, result.stderr[-4000:]
    return result


def record(style: str, init: int, task_success: bool = True, flagged: tuple[str, ...] = (), seconds: float = 30.0,
           task: str = "T-1") -> dict:
    return {"task": task, "style": style, "init_state": init, "task_success": task_success,
            "elegant_success": task_success and not flagged, "flagged": list(flagged), "steps": 200,
            "seconds": seconds}


def test_demo_check_shares_and_targets():
    records = [record("elegant", i) for i in range(9)] + [record("elegant", 9, task_success=False)]
    records += [record("off_centre", i, flagged=("target_pose",)) for i in range(8)]
    records += [record("off_centre", 8, flagged=("target_pose", "collision_free")), record("off_centre", 9)]
    table = summarise(records)["T-1"]
    assert table["elegant"]["task_success"] == 0.9 and table["elegant"]["elegant"] == 0.9
    assert table["off_centre"]["own"] == 0.9 and table["off_centre"]["only_own"] == 0.9
    assert table["elegant"]["episodes_per_minute"] == pytest.approx(2.0)
    text = markdown_table(records)
    assert "| T-1 | elegant | 10 | 90% (below target) | 90% |" in text  # task success must reach 95 %
    assert "| T-1 | off_centre | 10 | 100% | 10% | 90% | 90% | 2.0 |" in text


def test_demo_check_refuses_bad_arguments(tmp_path):
    log = tmp_path / "log.jsonl"
    result = call_main(demo_check_main, f"--log={log}", "--init_states=0")
    assert result.returncode == 2 and "--init_states must be within 1..50" in result.stderr
    result = call_main(demo_check_main, f"--log={log}", "--styles=wobbly")
    assert result.returncode == 2 and "unknown style(s) ['wobbly']" in result.stderr
    result = call_main(demo_check_main, f"--log={log}", "--tasks=T-9")
    assert result.returncode == 2 and "unknown LIBERO-Elegant task 'T-9'" in result.stderr
    assert not log.exists()


def test_collect_refuses_styles_a_task_cannot_show(tmp_path):
    result = call_main(collect_main, f"--dataset.root={tmp_path / 'ds'}", "--tasks=T-2", "--styles=off_centre")
    assert result.returncode == 2 and "none of --styles off_centre can be shown on T-2" in result.stderr
    assert not (tmp_path / "ds").exists()
    result = call_main(collect_main, f"--dataset.root={tmp_path / 'ds'}", "--styles=wobbly")
    assert result.returncode == 2 and "unknown style(s) ['wobbly']" in result.stderr


@pytest.mark.long
@pytest.mark.slow
def test_demo_check_runs_and_resumes(tmp_path):
    log = tmp_path / "checks.jsonl"
    command = [str(BIN / "lerobot-jiti-demo-check"), f"--log={log}", "--tasks=T-1", "--styles=elegant",
               "--init_states=1"]
    result = run(command)
    assert "| T-1 | elegant | 1 | 100% | 100% |" in result.stdout, result.stdout
    rerun = run(command)  # everything logged already: nothing runs again
    assert len(log.read_text().splitlines()) == 1 and rerun.stdout == result.stdout


#: (task, a violation style it shows): collected through the CLI with --styles, one episode each
VIOLATION_OF_TASK = {"T-0": "collision", "T-1": "premature_release", "T-2": "collision", "T-3": "misaligned",
                     "T-4": "collision", "T-5": "misaligned", "T-6": "collision", "T-7": "collision"}
#: the collect seed per task (3 unless listed): with seed 3's action noise T-6's collision push of init state 0
#: runs out of the task's 300 steps (the demonstrator's rates are docs/demonstrator.md's demo-check table)
SEED_OF_TASK = {"T-6": 4}


@pytest.mark.parametrize(
    ("task", "style"),
    [("T-1", "elegant")]
    + [pytest.param(task, style, marks=(pytest.mark.long, pytest.mark.slow))
       for task in VIOLATION_OF_TASK for style in ("elegant", VIOLATION_OF_TASK[task]) if (task, style) != ("T-1", "elegant")],
)
def test_collect_shows_the_requested_style_on_each_task(tmp_path, task, style):
    root = tmp_path / "ds"
    run([str(BIN / "lerobot-jiti-collect"), f"--dataset.root={root}", "--dataset.repo_id=local/d", f"--tasks={task}",
         "--episodes_per_task=1", f"--styles={style}", f"--seed={SEED_OF_TASK.get(task, 3)}"])
    (episode,) = json.loads((root / "meta" / "elegance_episodes.json").read_text())
    assert episode["task"] == task and episode["style"] == style and episode["task_success"], episode
    violated = {criterion for criterion, ok in episode["criteria"].items() if not ok}
    if style == "elegant":
        assert episode["elegant_success"] and not violated, episode["violations"]
    else:
        assert STYLE_CRITERION[style] in violated and not episode["elegant_success"], episode["violations"]
    segments = json.loads((root / "meta" / "elegance_segments.json").read_text())["segments"]
    assert any(s["label"] == ("elegant" if style == "elegant" else "violation") for s in segments)


def test_readme_demonstrator_table_is_the_committed_logs():
    """The demonstrator table (docs/demonstrator.md) is what `lerobot-jiti-demo-check --table_only` prints from
    the committed log (re-render it with that command after a new run)."""
    from lerobot_jiti.data.demo_check import load_log

    root = Path(__file__).resolve().parents[2]
    records = load_log(root / "docs" / "demonstrator" / "checks.jsonl")
    assert records, "docs/demonstrator/checks.jsonl is missing"
    readme = (root / "docs" / "demonstrator.md").read_text()
    start = readme.index("<!-- demo-check: generated by")
    block = readme[readme.index("\n", start) + 1 : readme.index("<!-- end demo-check -->")]
    assert block == markdown_table(records)


# --- where the hand grips and sets down: clear of the neighbours and the holder's walls ---------------------
@pytest.fixture(scope="module")
def task_env():
    """`task_env(task, init_state)` -> a reset LiberoElegantEnv (one per task, built once)."""
    from lerobot_jiti.envs.libero_elegant.env import LiberoElegantEnv

    cache: dict = {}

    def get(task: str, init_state: int):
        if task not in cache:
            cache[task] = LiberoElegantEnv(task, obs_type="state")
        env = cache[task]
        env.init_state_id = init_state
        env.reset(seed=0)
        return env

    yield get
    for env in cache.values():
        env.close()


@pytest.mark.parametrize(("task", "init_state", "obj", "neighbour", "by_handle"), [
    ("T-3", 0, "chefmate_8_frypan_1", "moka_pot_1", True),  # the palm over the handle clears the moka pot
    ("T-3", 1, "chefmate_8_frypan_1", "moka_pot_1", False),  # it would not: the pan is taken by its rim
    ("T-2", 11, "akita_black_bowl_1", "wine_bottle_1", False),  # the bowl's near rim is beside the bottle
])
def test_handle_and_rim_grips_keep_the_palm_clear_of_the_neighbours(task_env, task, init_state, obj, neighbour,
                                                                    by_handle):
    import numpy as np

    from lerobot_jiti.envs.libero_elegant.constraints import object_centre
    from lerobot_jiti.envs.libero_elegant.scene import collision_points
    from lerobot_jiti.envs.libero_elegant.scripted import (
        GRIP_CLEARANCE_M,
        _handle_grasp,
        _palm_clearance,
        _rim_grasp,
        grasp_pose,
    )

    env = task_env(task, init_state)
    sim = env._env.env
    neighbours = env.elegant_task.neighbours
    grasp = grasp_pose(sim, obj, neighbours)
    closing = np.array([np.cos(grasp.closing_yaw), np.sin(grasp.closing_yaw)])
    assert _palm_clearance(sim, grasp.point, closing, (neighbour,)) >= GRIP_CLEARANCE_M
    centre = object_centre(sim, obj)
    handle = _handle_grasp(sim, obj, centre, neighbours) if task == "T-3" else None
    assert (handle is not None and np.allclose(handle.point, grasp.point)) is by_handle
    if task == "T-2":  # the rim's side nearest the robot, the old grip, would have met the bottle
        near = _rim_grasp(sim, collision_points(sim, obj), centre, ())
        assert _palm_clearance(sim, near.point, np.array([-1.0, 0.0]), (neighbour,)) < GRIP_CLEARANCE_M


def test_t4_book_is_set_down_clear_of_the_back_wall(task_env):
    """The caddy's back wall rises above the fingertips of a hand holding the book on the back compartment's
    floor, its front divider does not: the placement moves along the fingers' closing line, away from the back
    wall, and the book reaches the floor gently (an elegant episode)."""
    import numpy as np

    from lerobot_jiti.envs.libero_elegant.scripted import WALL_SHIFT_M, ScriptedDemonstrator

    env = task_env("T-4", 2)
    script = ScriptedDemonstrator(env, "elegant")
    while script.phase != "PickAndPlace.lower":
        env.step(script.act())
    skill = script.skills[0]
    shift = skill._point[:2] - skill._placement_point()[:2]  # where it goes vs. the target's centre, at the start
    closing = np.array([np.cos(script.hand.closing_yaw()), np.sin(script.hand.closing_yaw())])
    terminated = truncated = False
    while not (terminated or truncated):
        _, _, terminated, truncated, info = env.step(script.act())
    assert 0.005 <= np.linalg.norm(shift) <= WALL_SHIFT_M + 1e-9
    assert abs(np.dot(shift, closing)) == pytest.approx(np.linalg.norm(shift), abs=2e-3)  # along the closing line
    assert shift[0] > 0  # away from the back wall (the compartment's -x side)
    assert info["task_success"] and info["elegant_success"], info["violations"]


def test_t7_book_is_tipped_slid_in_laid_down_and_pushed_in(task_env):
    """T-7: the way in, the shelf's front and its top compartment's floor come from the scene (middle plank top
    0.958 m); the book is carried tipped 30 deg, lies flat after the loosened-grip pivot, slides in gripped by its
    near end, is pushed in, and ends elegant: within 3 cm of the compartment's centre (the measured margin is 1.5 cm),
    the yellow books untouched."""
    import numpy as np

    from lerobot_jiti.envs.libero_elegant.constraints import object_centre, target_centre, tilt_and_turn
    from lerobot_jiti.envs.libero_elegant.scene import collision_points
    from lerobot_jiti.envs.libero_elegant.scripted import ScriptedDemonstrator, ShelveFlat

    env = task_env("T-7", 0)
    sim = env._env.env
    script = ScriptedDemonstrator(env, "elegant")
    (skill,) = script.skills
    assert isinstance(skill, ShelveFlat)
    assert skill.inward @ np.array([0.0, 1.0, 0.0]) > 0.99  # the shelf opens toward the books (-y)
    shelf = collision_points(sim, "wooden_two_layer_shelf_1")
    assert skill.front == pytest.approx(shelf[:, 1].min(), abs=1e-3)
    assert skill.floor == pytest.approx(0.958, abs=2e-3)
    yellow = np.concatenate([collision_points(sim, name) for name in ("yellow_book_1", "yellow_book_2")])
    assert skill.neighbour_far == pytest.approx(yellow[:, 1].max(), abs=1e-6)
    tilts: dict[str, float] = {}
    depths: dict[str, float] = {}
    terminated = truncated = False
    while not (terminated or truncated):
        phase = script.phase
        _, _, terminated, truncated, info = env.step(script.act())
        tilts.setdefault(phase, tilt_and_turn(sim, "black_book_1")[0])  # lies-flat tilt as each phase starts
        depths.setdefault(phase, float(object_centre(sim, "black_book_1") @ skill.inward))
    assert tilts["ShelveFlat.slide"] > 25.0 and tilts["ShelveFlat.slide_in"] < 10.0, tilts
    assert depths["ShelveFlat.free"] - depths["ShelveFlat.slide_in"] > 0.01, depths  # slid in while gripped
    assert list(tilts).index("ShelveFlat.palm_push") < list(tilts).index("ShelveFlat.poke")
    offset = object_centre(sim, "black_book_1") - target_centre(sim.object_states_dict[env.elegant_task.target])
    assert np.linalg.norm(offset[:2]) < 0.025 and info["elegant_success"], info["violations"]


def test_convex_chain_is_the_hulls_lower_or_upper_boundary():
    """T-7's back-off limit compares the hand's and the yellow books' outlines seen from above, place by place
    across the way in: the least `along` of a convex outline at each place is its hull's lower chain (interior
    and collinear points dropped), the most its upper chain."""
    import numpy as np

    from lerobot_jiti.envs.libero_elegant.scripted import _convex_chain

    # a diamond (0, -1), (1, 0), (0, 1), (-1, 0) with interior points and a point on an edge
    across = np.array([0.0, 1.0, 0.0, -1.0, 0.1, -0.2, 0.5])
    along = np.array([-1.0, 0.0, 1.0, 0.0, 0.2, -0.1, -0.5])
    lower, upper = _convex_chain(across, along, upper=False), _convex_chain(across, along, upper=True)
    assert lower.tolist() == [[-1.0, 0.0], [0.0, -1.0], [1.0, 0.0]]
    assert upper.tolist() == [[-1.0, 0.0], [0.0, 1.0], [1.0, 0.0]]
    places = np.array([-0.5, 0.25, 0.75])
    assert np.interp(places, lower[:, 0], lower[:, 1]) == pytest.approx([-0.5, -0.75, -0.25])
    assert np.interp(places, upper[:, 0], upper[:, 1]) == pytest.approx([0.5, 0.75, 0.25])


def test_benchmark_sample_has_one_episode_of_each_demonstrable_task():
    """The committed `tests/fixtures/libero_elegant_benchmark_sample/` (rebuilt by build_benchmark_sample.py)
    loads as a LeRobot dataset with one episode per benchmark task the demonstrator performs, each with its
    verdict, the task done (the flawed styles included), and rewards that follow its segments."""
    import numpy as np
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from lerobot_jiti.data.collect import COLLECTABLE_TASKS

    root = Path(__file__).resolve().parents[1] / "fixtures" / "libero_elegant_benchmark_sample"
    dataset = LeRobotDataset("local/libero_elegant_benchmark_sample", root=root)
    episodes = json.loads((root / "meta" / "elegance_episodes.json").read_text())
    assert [e["task"] for e in episodes] == [t for t in COLLECTABLE_TASKS if t.startswith("T-")]
    assert dataset.meta.total_episodes == len(episodes)
    table = dataset.hf_dataset.select_columns(["episode_index", "next.reward"]).with_format("numpy")[:]
    segments = json.loads((root / "meta" / "elegance_segments.json").read_text())["segments"]
    for index, episode in enumerate(episodes):
        rewards = table["next.reward"][table["episode_index"] == index]
        elegant = [s for s in segments if s["episode"] == index and s["label"] == "elegant"]
        assert (rewards.sum() > 0) == bool(elegant) == episode["elegant_success"], episode
        assert episode["task_success"], episode
        assert np.isin(rewards, (0.0, 1.0)).all()


@pytest.mark.parametrize(("style", "noise_hold"), [("elegant", 1), ("jittery", 8), ("elegant", 8)])
def test_collected_frames_record_the_demonstrators_clean_action(task_env, monkeypatch, style, noise_hold):
    """DART-style corrective demonstrations: the collector executes the noisy action but records the clean one
    the demonstrator chose from the state the noise led to (a policy imitating the data learns to steer back, not
    to reproduce the noise); `jittery` records what it executed, its noise being the flaw it shows. Both actions
    are logged as the collector's episode runs: the frames hold exactly one of them. With `noise_hold` the
    corrective noise is one draw per block of that many steps (a drift), `jittery`'s stays fresh every step."""
    import numpy as np

    from lerobot_jiti.data.collect import JITTERY_NOISE, run_episode
    from lerobot_jiti.envs.libero_elegant.scripted import ScriptedDemonstrator

    executed, clean = [], []
    act = ScriptedDemonstrator.act

    def logged_act(script: ScriptedDemonstrator) -> np.ndarray:
        executed.append(act(script))
        clean.append(script.clean_action.copy())
        return executed[-1]

    monkeypatch.setattr(ScriptedDemonstrator, "act", logged_act)
    noise = 0.03 if style == "elegant" else JITTERY_NOISE
    frames, _ = run_episode(task_env("T-1", 0), style, noise, np.random.default_rng(11), cameras=False,
                            noise_hold=noise_hold)
    recorded = np.stack([frame["action"] for frame in frames])
    executed, clean = np.stack(executed), np.stack(clean)
    np.testing.assert_allclose(recorded, clean if style == "elegant" else executed, atol=1e-6)
    difference = executed - clean
    assert np.all(difference[:, 3:] == 0.0)  # only the translation is noisy
    unclipped = (np.abs(executed[:, :3]) < 1.0) & (np.abs(clean[:, :3]) < 1.0)
    held = 1 if style == "jittery" else noise_hold
    block_start = difference[np.arange(len(difference)) // held * held, :3]
    both = unclipped & unclipped[np.arange(len(difference)) // held * held]
    np.testing.assert_allclose(difference[:, :3][both], block_start[both], atol=1e-9)  # one draw per block
    changes = np.any(np.abs(np.diff(difference[:, :3], axis=0)) > 1e-9, axis=1)
    assert changes.mean() > (0.9 if held == 1 else 0.0) and (held == 1 or changes.mean() < 2.0 / held)
    draws = block_start[::held][both[::held]]  # the first step of each block: one value per draw
    assert np.std(draws) == pytest.approx(noise, rel=0.2 if held == 1 else 0.35)


def test_a_round_can_is_gripped_with_the_palm_clear_of_its_neighbours(task_env):
    """A can may be gripped at any heading; the hand's own put its palm (10 cm out along the fingers) onto the
    orange juice beside G-tomato_sauce's short can in 49 of 50 demonstrations: the grip turns clear of it."""
    import numpy as np

    from lerobot_jiti.envs.libero_elegant.scripted import GRIP_CLEARANCE_M, _closing_yaw, _palm_clearance, grasp_pose

    env = task_env("G-tomato_sauce", 0)
    sim, task = env._env.env, env.elegant_task
    grasp = grasp_pose(sim, task.manipulated, task.neighbours)

    def clearance(heading: float) -> float:
        return _palm_clearance(sim, grasp.point, np.array([np.cos(heading), np.sin(heading)]), task.neighbours)

    assert clearance(_closing_yaw(sim)) < GRIP_CLEARANCE_M  # the hand's own heading: onto the orange juice
    assert grasp.closing_yaw is not None and clearance(grasp.closing_yaw) >= GRIP_CLEARANCE_M
    assert grasp_pose(sim, task.manipulated, ()).closing_yaw is None  # nothing beside it: the hand's own heading


def test_a_missed_grasp_is_taken_again_from_above():
    """T-0: the grasp point moved 5 cm beside the ketchup, the fingers close on nothing; the demonstrator opens,
    takes its grasp pose anew and places the ketchup (the recovery a noisy hand's demonstrations then show; the
    learned base's most common time-out on T-0 and T-3 is such a miss, without one)."""
    import dataclasses

    import numpy as np

    from lerobot_jiti.envs.libero_elegant.scripted import ScriptedDemonstrator

    from lerobot_jiti.envs.libero_elegant.env import LiberoElegantEnv

    env = LiberoElegantEnv("T-0", obs_type="state", episode_length=400)  # the retry takes ~60 steps more
    env.init_state_id = 0
    env.reset(seed=0)
    script = ScriptedDemonstrator(env, "elegant")
    (skill,) = script.skills
    skill.grasp = dataclasses.replace(skill.grasp, point=skill.grasp.point + np.array([0.0, 0.05, 0.0]))
    phases, terminated, truncated = [], False, False
    try:
        while not (terminated or truncated):
            phases.append(script.phase)
            _, _, terminated, truncated, info = env.step(script.act())
    finally:
        env.close()
    assert skill.regrasps == 1 and "PickAndPlace.reopen" in phases
    assert phases.index("PickAndPlace.reopen") < phases.index("PickAndPlace.lift")
    assert info["task_success"], info["violations"]

