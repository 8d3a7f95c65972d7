"""Physical quantities of a LIBERO (robosuite / MuJoCo) scene that the elegance checks measure.

Everything here reads the simulator and nothing decides: poses, an object's centre of mass, the tilt and turn
of an object since a reference orientation, contacts, and the fastest downward speed of an object over the
physics sub-steps of one control step. `constraints.py` compares them with `tolerances.py`.
"""

from __future__ import annotations

from typing import Any

import numpy as np

ROBOT_GEOM_PREFIXES = ("robot0_", "gripper0_")
FINGER_GEOMS = ("gripper0_finger1", "gripper0_finger2")
WORLD_UP = np.array([0.0, 0.0, 1.0])


def model_of(env: Any, name: str) -> Any:
    """The robosuite model of a LIBERO object or fixture."""
    if name in env.objects_dict:
        return env.objects_dict[name]
    return env.fixtures_dict[name]


def is_movable(env: Any, name: str) -> bool:
    """LIBERO objects (free joint) move; fixtures (stove, shelf, caddy, cabinet) are welded to the world."""
    return name in env.objects_dict and bool(env.objects_dict[name].joints)


def body_position(env: Any, name: str) -> np.ndarray:
    """World position (m) of the object's body origin (what LIBERO's own predicates use)."""
    return np.array(env.sim.data.body_xpos[env.obj_body_id[name]])


def body_rotation(env: Any, name: str) -> np.ndarray:
    """World orientation of the object's body as a (3, 3) rotation matrix."""
    return np.array(env.sim.data.body_xmat[env.obj_body_id[name]]).reshape(3, 3)


# --- centre ------------------------------------------------------------------------------------------------
def centre_of_mass(env: Any, name: str) -> np.ndarray:
    """World position (m) of the object's centre of mass (MuJoCo's, from its geoms' mass distribution).

    What a placement is judged on: the body origin of LIBERO's meshes is often not their middle (the books': at
    their bottom and 1.25 cm off sideways), and the middle of a bounding box is not the middle of an object with
    a handle (the frying pan's box centre lies 8 cm up its handle, its centre of mass 2.4 cm from the pan's
    axis). For the boxes, cans and books of these scenes the centre of mass is the bounding-box centre to < 1 mm.
    """
    return np.array(env.sim.data.subtree_com[env.obj_body_id[name]])


def geom_corners(model: Any, data: Any, geom: int) -> np.ndarray:
    """World corners (8, 3) of the bounding box of one geom (MuJoCo model / data, geom id)."""
    signs = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], dtype=float)
    centre, half = model.geom_aabb[geom, :3], model.geom_aabb[geom, 3:]
    return data.geom_xpos[geom] + (centre + signs * half) @ data.geom_xmat[geom].reshape(3, 3).T


def geom_points(model: Any, data: Any, geom: int) -> np.ndarray:
    """World points (N, 3) of one geom's shape: a mesh's vertices (MuJoCo collides with their convex hull), the
    corners of any other geom's bounding box."""
    if model.geom_type[geom] != 7:  # mjGEOM_MESH
        return geom_corners(model, data, geom)
    mesh = model.geom_dataid[geom]
    start, count = model.mesh_vertadr[mesh], model.mesh_vertnum[mesh]
    return model.mesh_vert[start:start + count] @ data.geom_xmat[geom].reshape(3, 3).T + data.geom_xpos[geom]


def collision_points(env: Any, name: str) -> np.ndarray:
    """Corners (N, 3), in world coordinates, of the bounding boxes of an object's collision geoms: its extent
    (top, bottom, footprint) as the scripted demonstrator plans with it."""
    model, data = env.sim.model._model, env.sim.data._data
    return np.concatenate([geom_corners(model, data, model.geom(geom).id) for geom in model_of(env, name).contact_geoms])


def body_extents(env: Any, name: str) -> np.ndarray:
    """Extent (m) of the object's collision geometry along each of its body axes, (3,)."""
    local = (collision_points(env, name) - body_position(env, name)) @ body_rotation(env, name)
    return np.ptp(local, axis=0)


# --- orientation -------------------------------------------------------------------------------------------
def tilt_and_turn_degrees(reference: np.ndarray, current: np.ndarray) -> tuple[float, float]:
    """How far an object tipped and turned between two world orientations ((3, 3) rotation matrices).

    tilt: angle between world up and the object's initial up direction carried along with it (the body-frame
        vector that pointed up at the reference), whatever the body's own axes are.
    turn: rotation about the vertical, the twist of the swing-twist decomposition of the relative rotation.
    """
    relative = current @ reference.T
    carried_up = relative @ WORLD_UP
    tilt = float(np.degrees(np.arccos(np.clip(carried_up[2], -1.0, 1.0))))
    w, z = _quaternion_w_z(relative)
    return tilt, float(np.degrees(abs(2.0 * np.arctan2(z, w))))  # w >= 0: in [0, 180]


def _quaternion_w_z(rotation: np.ndarray) -> tuple[float, float]:
    """The w and z components of a rotation matrix's unit quaternion (sign-consistent, w >= 0)."""
    w = np.sqrt(max(0.0, 1.0 + rotation[0, 0] + rotation[1, 1] + rotation[2, 2])) / 2.0
    z = np.sqrt(max(0.0, 1.0 - rotation[0, 0] - rotation[1, 1] + rotation[2, 2])) / 2.0
    return float(w), float(np.copysign(z, rotation[1, 0] - rotation[0, 1]))


def rotation_angle_degrees(first: np.ndarray, second: np.ndarray) -> np.ndarray:
    """Angle (deg) between unit quaternions (..., 4), elementwise over leading dimensions."""
    dot = np.clip(np.abs(np.sum(first * second, axis=-1)), 0.0, 1.0)
    return np.degrees(2.0 * np.arccos(dot))


# --- contacts ----------------------------------------------------------------------------------------------
def contact_map(env: Any) -> dict[str, set[str]]:
    """Every named geom in contact -> the named geoms it touches, from one pass over MuJoCo's contacts."""
    names = getattr(env, "_jiti_geom_names", None)
    if names is None or len(names) != env.sim.model.ngeom:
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
    own = model_of(env, name).contact_geoms
    return set().union(*(contacts.get(geom, ()) for geom in own)) - set(own)


def touches(env: Any, name: str, other: str, contacts: dict[str, set[str]] | None = None) -> bool:
    return bool(contacts_of(env, name, contacts) & set(model_of(env, other).contact_geoms))


def touches_robot(contacts: set[str]) -> bool:
    return any(geom.startswith(ROBOT_GEOM_PREFIXES) for geom in contacts)


def is_grasping(env: Any, name: str, contacts: dict[str, set[str]] | None = None) -> bool:
    """Both fingers of the robot's gripper touch the object (robosuite's `_check_grasp` only looks at the
    finger pads, which LIBERO's objects are often held without)."""
    contacts = contacts_of(env, name, contacts)
    return any(FINGER_GEOMS[0] in g for g in contacts) and any(FINGER_GEOMS[1] in g for g in contacts)


# --- physics sub-steps -------------------------------------------------------------------------------------
class SubstepFallProbe:
    """The fastest downward speed (m/s) of one object over the physics sub-steps of each control step.

    robosuite runs 25 MuJoCo steps (2 ms) per 20 Hz control step; sampling the speed once per control step
    misses most of an impact (a falling object gains g x 50 ms = 0.49 m/s between samples). The probe wraps
    this simulation's `step` and reads the object's free-joint vertical velocity after every sub-step (one
    array read, ~1 us). A hard reset builds a new simulation: `attach` again after every reset.
    """

    def __init__(self) -> None:
        self._sim: Any = None
        self._dof = 0
        self._fastest_fall = 0.0

    def attach(self, env: Any, name: str) -> None:
        sim = env.sim
        joint = model_of(env, name).joints[0]
        self._dof = int(sim.model._model.joint(joint).dofadr[0]) + 2  # free joint: vx, vy, vz, wx, wy, wz
        self._qvel = sim.data._data.qvel
        if self._sim is not sim:
            original_step = type(sim).step.__get__(sim)

            def step_and_sample() -> None:
                original_step()
                self.sample()

            sim.step = step_and_sample
            self._sim = sim
        self._fastest_fall = 0.0

    def sample(self) -> None:
        """Read the object's vertical velocity after one sub-step (called by the wrapped `step`)."""
        fall = -float(self._qvel[self._dof])
        if fall > self._fastest_fall:
            self._fastest_fall = fall

    def take(self) -> float:
        """The fastest downward speed since the last call (0 when it only rose or rested), then reset."""
        fastest, self._fastest_fall = self._fastest_fall, 0.0
        return fastest
