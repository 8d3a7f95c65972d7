"""LIBERO-Elegant verdicts against physical ground truth.

Scenes are set up by hand (objects put at chosen poses through MuJoCo state, the arm held still) and judged
through `env.step`, on both sides of every threshold, in tasks of different kinds: basket (T-0), caddy (T-4,
T-5) and shelf (T-7) with books, bowl on plate (T-2) and pushing (T-6). Objects placed this way were never
grasped, so the drop check is also shown to work for an object that arrives ungrasped.
"""

from __future__ import annotations

import numpy as np
import pytest

from lerobot_jiti.envs.libero_elegant import tolerances as tol

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning")


@pytest.fixture(scope="module")
def scene():
    """`scene(task)` -> a `Scene` on a freshly reset env of that task (init state 0); envs built once each."""
    from lerobot_jiti.envs.libero_elegant.env import LiberoElegantEnv
    from lerobot_jiti.testing.scenes import Scene

    cache: dict = {}

    def get(task: str):
        if task not in cache:
            cache[task] = LiberoElegantEnv(task, obs_type="state")
        env = cache[task]
        env.init_state_id = 0
        env.reset(seed=0)
        return Scene(env)

    yield get
    for env in cache.values():
        env.close()


def checks(info: dict) -> set[str]:
    return {v["check"] for v in info["violations"]}


def violation(info: dict, check: str) -> dict:
    return next(v for v in info["violations"] if v["check"] == check)


# --- drops: impact from the physics sub-steps ------------------------------------------------------------
PLACEMENTS = {  # task -> (object, target, lift of the first placement above the target's centre)
    "T-0": ("ketchup_1", "basket_1_contain_region", 0.15),
    "T-5": ("black_book_1", "desk_caddy_1_right_contain_region", 0.10),
    "T-6": ("plate_1", "main_table_stove_front_region", 0.10),
}


LONG = (pytest.mark.long, pytest.mark.slow)  # left out of the default run; `-m "not slow"` too


@pytest.mark.parametrize(
    ("task", "height"),
    [("T-0", h) for h in (0.015, 0.04, 0.08)] + [("T-5", h) for h in (0.015, 0.045)]
    + [("T-6", h) for h in (0.015, 0.05)]
    + [pytest.param(task, h, marks=LONG) for task, h in
       (("T-0", 0.0), ("T-0", 0.02), ("T-0", 0.06), ("T-0", 0.12), ("T-5", 0.08), ("T-6", 0.08))],
)
def test_drop_flagged_from_a_free_fall_over_3_cm_and_its_height_measured(scene, task, height):
    """Released `height` above where it rests (never grasped): <= 2 cm is a placement, >= 4 cm a drop, and the
    reported impact is the free fall's (the old 20 Hz sampling read 4-8 cm falls as <= 0.8 m/s)."""
    obj, target, lift = PLACEMENTS[task]
    s = scene(task)
    rotation = aligned_with_compartment(s) if task == "T-5" else None
    rest = s.resting_centre(obj, s.target(target) + [0, 0, lift], rotation)
    s.place(obj, rest + [0, 0, height], rotation)
    info = s.run(60)
    assert info["task_success"], info["violations"]
    dropped = height > tol.DROP_HEIGHT_TOLERANCE_M
    assert ("drop" in checks(info)) is dropped, info["violations"]
    if dropped:
        measured_height = violation(info, "drop")["value"] ** 2 / (2 * tol.GRAVITY_MPS2)
        assert measured_height == pytest.approx(height, abs=0.012), info["violations"]
        assert {v["criterion"] for v in info["violations"]} == {"task_sequence"}
    else:
        assert info["elegant_success"], info["violations"]


# --- tilt and turn ---------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("task", "obj", "axis", "degrees", "aligned"),
    [
        # LIBERO's bottles have a horizontal body z axis: tilt is measured from the initial up direction
        ("T-0", "ketchup_1", "x", 90, False),  # lying on its side
        ("T-0", "ketchup_1", "y", 39, False),  # leaning
        ("T-0", "ketchup_1", "x", 12, True),
        ("T-0", "ketchup_1", "y", -12, True),
        ("T-0", "ketchup_1", "z", 45, False),  # turned
        ("T-0", "ketchup_1", "z", -20, True),
        # the pan has a vertical body z axis: turning must register too
        ("T-3", "chefmate_8_frypan_1", "x", 25, False),
        ("T-3", "chefmate_8_frypan_1", "y", -15, True),
        ("T-3", "chefmate_8_frypan_1", "z", -25, True),
        ("T-3", "chefmate_8_frypan_1", "z", 90, False),  # the pan's handle turned away
        # a bowl looks the same turned: only its tilt counts
        ("T-2", "akita_black_bowl_1", "z", 90, True),
        ("T-2", "akita_black_bowl_1", "x", 30, False),
    ],
)
def test_orientation_aligned_measures_tilt_about_each_axis_and_turn(scene, task, obj, axis, degrees, aligned):
    from lerobot_jiti.envs.libero_elegant.constraints import tilt_and_turn
    from lerobot_jiti.testing.scenes import rotated

    s = scene(task)
    s.place(obj, s.centre(obj) + [0, 0, 0.2], rotated(s, obj, axis, degrees))
    tilt, turn = tilt_and_turn(s.inner, obj)
    assert (tilt, turn) == pytest.approx((abs(degrees), 0.0) if axis != "z" else (0.0, abs(degrees)), abs=0.05)
    assert s.inner._eval_predicate(["isorientationaligned", obj]) is aligned


def test_bottle_lying_in_the_basket_fails_pose_alignment_only(scene):
    from lerobot_jiti.testing.scenes import rotated

    s = scene("T-0")
    lying = rotated(s, "ketchup_1", "x", 90)
    s.place("ketchup_1", s.resting_centre("ketchup_1", s.target("basket_1_contain_region") + [0, 0, 0.1], lying), lying)
    info = s.run(60)
    assert info["task_success"] and not info["elegant_success"]
    assert checks(info) == {"isorientationaligned"} and violation(info, "isorientationaligned")["value"] > 80


# --- T-7: the book must lie flat on the shelf ------------------------------------------------------------
def test_t7_book_cannot_stand_in_the_shelfs_top_compartment(scene):
    """Why T-7's book is judged lying flat: standing it is as tall as the compartment is high, and leaning at the
    tilt tolerance it is taller still."""
    from lerobot_jiti.envs.libero_elegant.constraints import body_axes_by_extent
    from lerobot_jiti.envs.libero_elegant.scene import body_extents, geom_corners, model_of

    s = scene("T-7")
    inner = s.inner
    extents = body_extents(inner, "black_book_1")
    thin, _, long = body_axes_by_extent(inner, "black_book_1")
    height, thickness = extents[long], extents[thin]
    model, data = inner.sim.model._model, inner.sim.data._data
    planks = [geom_corners(model, data, model.geom(g).id) for g in model_of(inner, "wooden_two_layer_shelf_1").contact_geoms]
    planks = [p for p in planks if np.ptp(p[:, 2]) < 0.01]  # the horizontal ones (the walls are 21 cm tall)
    middle_z = s.target("wooden_two_layer_shelf_1_top_region")[2]
    floor = max(p[:, 2].max() for p in planks if p[:, 2].max() < middle_z)  # top of the plank under the region
    ceiling = min(p[:, 2].min() for p in planks if p[:, 2].min() > middle_z)  # underside of the one above it
    clear_height = ceiling - floor
    lean = np.radians(tol.TILT_TOLERANCE_DEG)
    assert height >= clear_height - 0.001
    assert height * np.cos(lean) + thickness * np.sin(lean) > clear_height


@pytest.mark.parametrize(("tip", "turn", "aligned"), [(0, 0, True), (0, 25, True), (0, 40, False), (0, 90, True),
                                                      (25, 0, False), (15, 0, True), (90, 0, False)])
def test_t7_book_is_aligned_lying_flat_and_square_to_the_shelf(scene, tip, turn, aligned):
    """Lying on either broad face, its long side along either of the shelf's walls within the turn tolerance;
    tipped from flat by more than the tilt tolerance (standing up: 90 deg) it is not aligned."""
    from lerobot_jiti.envs.libero_elegant.constraints import body_axes_by_extent, tilt_and_turn
    from lerobot_jiti.testing.scenes import _rotation_about, laid_flat, rotation_about_axis

    s = scene("T-7")
    book = "black_book_1"
    flat = laid_flat(s, book)
    long = flat[:, body_axes_by_extent(s.inner, book)[2]]
    square = _rotation_about("z", -np.degrees(np.arctan2(long[1], long[0])) + turn) @ flat  # long side along x
    middle = square[:, body_axes_by_extent(s.inner, book)[1]]  # tip about the book's middle axis (horizontal)
    tipped = rotation_about_axis(middle, np.radians(tip)) @ square
    s.place(book, s.centre(book) + [0, 0, 0.2], tipped)
    tilt, measured_turn = tilt_and_turn(s.inner, book)
    assert tilt == pytest.approx(tip, abs=0.1)
    if tip == 0:
        assert measured_turn == pytest.approx(abs((turn + 45) % 90 - 45), abs=0.1)
    assert s.inner._eval_predicate(["isorientationaligned", book]) is aligned


# --- centre: the centre of mass --------------------------------------------------------------------------
@pytest.mark.parametrize(("pan_axis_on_centre", "precise"), [(True, True), (False, False)])
def test_frying_pan_is_judged_on_its_centre_of_mass_not_its_bounding_box(scene, pan_axis_on_centre, precise):
    """The pan's bounding box reaches 26 cm up its handle: its middle is 8 cm from the pan's axis (the body
    origin), its centre of mass 2.4 cm. A pan centred on the burner is precisely on it; one whose bounding-box
    middle is on the burner's centre (pan 8 cm off) is not."""
    from lerobot_jiti.envs.libero_elegant.scene import body_position, collision_points

    s = scene("T-3")
    pan, target = "chefmate_8_frypan_1", "flat_stove_1_cook_region"
    com_from_axis = s.centre(pan) - body_position(s.inner, pan)
    points = collision_points(s.inner, pan)
    box_middle_from_axis = (points.min(axis=0) + points.max(axis=0)) / 2 - body_position(s.inner, pan)
    assert 0.015 < np.linalg.norm(com_from_axis[:2]) < 0.03 and np.linalg.norm(box_middle_from_axis[:2]) > 0.07
    axis = s.target(target) if pan_axis_on_centre else s.target(target) - box_middle_from_axis
    s.place(pan, axis + com_from_axis + [0, 0, 0.05])
    assert s.inner._eval_predicate(["ispreciselyon", pan, target]) is precise


def test_t6_cream_cheese_stands_in_the_plates_goal_footprint(scene):
    """Why T-6 does not count the cream cheese as a neighbour: a plate within the precision tolerance of the
    goal region's centre overlaps the cheese's start place, so the plate must push it."""
    from lerobot_jiti.envs.libero_elegant.scene import collision_points
    from lerobot_jiti.envs.libero_elegant.tasks import TASKS

    s = scene("T-6")
    assert "cream_cheese_1" not in TASKS["T-6"].neighbours
    plate, cheese = collision_points(s.inner, "plate_1"), collision_points(s.inner, "cream_cheese_1")
    radius = np.ptp(plate[:, 0]) / 2
    centre = s.target("main_table_stove_front_region")
    nearest_plate_centre = centre + [0, -tol.PRECISE_PLACEMENT_TOLERANCE_M, 0]  # closest allowed to the cheese
    lo, hi = cheese.min(axis=0), cheese.max(axis=0)
    gap = np.linalg.norm(np.clip(nearest_plate_centre[:2], lo[:2], hi[:2]) - nearest_plate_centre[:2])
    assert radius - gap > 0.025  # overlap of the plate's rim over the cheese, in metres


# --- centre: books (centre of mass = middle of their collision box) ---------------------------------------
@pytest.mark.parametrize(("offset", "precise"), [(0.02, True), (-0.02, True), (0.035, False), (-0.035, False)])
def test_book_centre_tolerance_is_symmetric_about_its_centre(scene, offset, precise):
    """The book's body origin is 1.25 cm off its middle along its width: the 3 cm tolerance must be 3 cm both ways."""
    from lerobot_jiti.envs.libero_elegant.constraints import centre_offset
    from lerobot_jiti.envs.libero_elegant.scene import body_rotation

    s = scene("T-7")
    target = "wooden_two_layer_shelf_1_top_region"
    width_axis = body_rotation(s.inner, "black_book_1")[:, 1]  # the axis along which the origin is off-centre
    width_axis[2] = 0.0
    s.place("black_book_1", s.target(target) + offset * width_axis / np.linalg.norm(width_axis) + [0, 0, 0.07])
    assert centre_offset(s.inner, "black_book_1", target) == pytest.approx(abs(offset), abs=1e-6)
    assert s.inner._eval_predicate(["ispreciselyon", "black_book_1", target]) is precise


@pytest.mark.parametrize(("offset", "precise"), [(-0.01, True), (0.025, True), (-0.04, False), (0.045, False)])
def test_off_centre_placement_on_the_shelf_judged_after_settling(scene, offset, precise):
    from lerobot_jiti.envs.libero_elegant.constraints import centre_offset

    from lerobot_jiti.testing.scenes import laid_flat

    s = scene("T-7")
    target = "wooden_two_layer_shelf_1_top_region"
    spot = s.target(target) + [offset, 0, -0.03]
    flat = laid_flat(s, "black_book_1")
    s.place("black_book_1", s.resting_centre("black_book_1", spot, flat), flat)
    info = s.run(60)
    assert info["task_success"] and info["elegant_success"] is precise, info["violations"]
    assert checks(info) == (set() if precise else {"ispreciselyon"})
    assert centre_offset(s.inner, "black_book_1", target) == pytest.approx(abs(offset), abs=0.003)


# --- settling: every movable object, creep included, and the hold ----------------------------------------
def test_success_waits_while_the_object_creeps_below_the_old_speed_limit(scene):
    """A plate creeping at 1 cm/s (under the old 2 cm/s rest speed) on its target is not settled."""
    s = scene("T-6")
    spot = s.resting_centre("plate_1", s.target("main_table_stove_front_region") + [0, 0, 0.05])
    for step in range(40):  # 0.5 mm per 50 ms step
        s.place("plate_1", spot + [0.0005 * step, 0, 0])
        info = s.run(1)
        assert not info["task_success"], f"judged while creeping, at step {step}"
    info = s.run(60)
    assert info["task_success"] and s.env._steps >= 40 + tol.HOLD_STEPS, "judged before the hold after the creep"


def test_success_waits_for_a_slowly_turning_book_and_for_moving_neighbours(scene):
    s = scene("T-5")
    target = s.target("desk_caddy_1_right_contain_region")
    rest = s.resting_centre("black_book_1", target + [0, 0, 0.08])
    from lerobot_jiti.testing.scenes import rotated

    start = rotated(s, "black_book_1", "z", 0)
    for step in range(30):  # 0.1 deg per step = 2 deg/s: a book tipping or turning slowly
        s.place("black_book_1", rest, rotated(s, "black_book_1", "z", 0.1) if step else start)
        assert not s.run(1)["task_success"]
    mug = s.centre("white_yellow_mug_1")
    for step in range(30):  # a neighbour (the mug) sliding 0.5 mm per step keeps the scene unsettled
        s.place("white_yellow_mug_1", mug + [0.0005 * step, 0, 0])
        assert not s.run(1)["task_success"]
    info = s.run(60)
    assert info["task_success"], info["violations"]


def test_verdict_is_the_one_after_the_hold(scene):
    """Success is reported only after the goal and verdict held for HOLD_STEPS in a settled scene."""
    s = scene("T-0")
    s.place("ketchup_1", s.resting_centre("ketchup_1", s.target("basket_1_contain_region") + [0, 0, 0.1]))
    steps = 0
    while not s.run(1)["task_success"]:
        steps += 1
        assert steps < 60
    assert steps + 1 == tol.SETTLE_WINDOW_STEPS + tol.HOLD_STEPS


# --- holder and neighbours -------------------------------------------------------------------------------
@pytest.mark.parametrize(("task", "holder", "shove", "flagged"),
                         [("T-0", "basket_1", 0.05, True), ("T-0", "basket_1", 0.01, False),
                          ("T-2", "plate_1", 0.05, True)])
def test_shoving_a_movable_holder_is_a_collision(scene, task, holder, shove, flagged):
    s = scene(task)
    s.place(holder, s.centre(holder) + [shove, 0, 0.002])
    info = s.run(5, until_done=False)
    assert ("holder_displaced" in checks(info)) is flagged, info["violations"]
    if flagged:
        assert violation(info, "holder_displaced")["criterion"] == "collision_free"
        assert violation(info, "holder_displaced")["value"] == pytest.approx(shove, abs=0.005)


@pytest.mark.parametrize(("task", "neighbour", "shift", "flagged"),
                         [("T-0", "milk_1", 0.01, False), ("T-0", "milk_1", 0.03, True),
                          ("T-7", "yellow_book_1", 0.03, True), ("T-6", "akita_black_bowl_1", 0.012, False)])
def test_neighbour_displacement_both_sides_of_the_tolerance(scene, task, neighbour, shift, flagged):
    s = scene(task)
    s.place(neighbour, s.centre(neighbour) + [0, shift, 0.001])
    info = s.run(5, until_done=False)
    assert ("neighbour_displaced" in checks(info)) is flagged, info["violations"]


def test_fixture_holders_are_not_watched_for_displacement(scene):
    assert not scene("T-5").env.monitor.holder_is_watched
    assert scene("T-0").env.monitor.holder_is_watched


# --- T-4 / T-5: the caddy's compartments -------------------------------------------------------------------
def aligned_with_compartment(s, degrees: float = 0.0):
    """The book's orientation turned so its thickness (body x) runs along the compartment's x, plus `degrees`."""
    from lerobot_jiti.envs.libero_elegant.scene import body_rotation
    from lerobot_jiti.testing.scenes import rotated

    rotation = body_rotation(s.inner, "black_book_1")
    return rotated(s, "black_book_1", "z", degrees - np.degrees(np.arctan2(rotation[1, 0], rotation[0, 0])))


@pytest.mark.parametrize(("task", "region"), [("T-4", "desk_caddy_1_back_contain_region"),
                                              ("T-5", "desk_caddy_1_right_contain_region")])
def test_upright_book_on_the_compartment_floor_is_an_elegant_success(scene, task, region):
    """LIBERO's own `In` fails on the back compartment's floor (the book's origin is 3.5 mm below the region),
    so T-4's goal judges the book's centre of mass (IsInside); T-5's right compartment works either way."""
    s = scene(task)
    upright = aligned_with_compartment(s, 180.0)  # spine the other way round: still aligned
    s.place("black_book_1", s.resting_centre("black_book_1", s.target(region) + [0, 0, 0.08], upright), upright)
    info = s.run(60)
    assert info["task_success"] and info["elegant_success"], info["violations"]
    if task == "T-4":
        assert not s.inner._eval_predicate(["in", "black_book_1", region])  # LIBERO's In, for the record
        assert s.inner._eval_predicate(["isinside", "black_book_1", region])


@pytest.mark.parametrize(("task", "degrees", "turn", "aligned"),
                         [("T-4", 0, 0, True), ("T-4", 180, 0, True), ("T-4", 20, 20, True), ("T-4", -45, 45, False),
                          ("T-4", 90, 90, False), ("T-5", 90, 0, True), ("T-5", 40, 40, False)])
def test_caddy_books_turn_is_measured_against_the_compartment(scene, task, degrees, turn, aligned):
    """The books start turned 90-135 deg from the compartments: their turn counts against the compartment's walls
    (T-4's is narrow: either way round; T-5's is square: along either wall)."""
    from lerobot_jiti.envs.libero_elegant.constraints import tilt_and_turn

    s = scene(task)
    s.place("black_book_1", s.centre("black_book_1") + [0, 0, 0.2], aligned_with_compartment(s, degrees))
    assert tilt_and_turn(s.inner, "black_book_1") == pytest.approx((0.0, turn), abs=0.05)
    assert s.inner._eval_predicate(["isorientationaligned", "black_book_1"]) is aligned


# --- bad input ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("action", "message"),
    [
        (np.array([0, 0, np.nan, 0, 0, 0, -1.0]), r"non-finite entries at indices \[2\]"),
        (np.array([np.inf, 0, 0, 0, 0, 0, -np.inf]), r"non-finite entries at indices \[0, 6\]"),
        (np.zeros(6), r"shape \(7,\).*got shape \(6,\)"),
        (np.zeros((1, 7)), r"got shape \(1, 7\)"),
        ("open", r"got shape \(\)|got a str"),
    ],
)
def test_bad_actions_are_refused_with_what_to_send(scene, action, message):
    s = scene("T-6")
    with pytest.raises(ValueError, match=message):
        s.env.step(action)


def test_closed_env_refuses_step_and_reset_and_unknown_tasks_list_the_valid_ones():
    from lerobot_jiti.envs.libero_elegant.env import LiberoElegantEnv

    with pytest.raises(ValueError, match=r"unknown LIBERO-Elegant task 'T-9'; valid tasks: T-0, T-1, .*G-milk"):
        LiberoElegantEnv("T-9", obs_type="state")
    env = LiberoElegantEnv("T-6", obs_type="state")
    env.reset(seed=0)
    env.close()
    for call in (lambda: env.step(np.zeros(7)), lambda: env.reset(seed=0)):
        with pytest.raises(RuntimeError, match="closed LiberoElegantEnv .*create a new env"):
            call()


# --- one source of truth for the tolerances ----------------------------------------------------------------
def test_readme_tolerance_table_is_rendered_from_the_source():
    from pathlib import Path

    readme = (Path(__file__).resolve().parents[2] / "README.md").read_text()
    assert tol.tolerance_table() in readme
    assert "IsGrasping" not in readme
    assert tol.DROP_SPEED_TOLERANCE_MPS == pytest.approx(np.sqrt(2 * 9.81 * tol.DROP_HEIGHT_TOLERANCE_M))
