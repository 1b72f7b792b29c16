"""The exoskeleton humanoid: its MJCF, its loader and the named groups the rest of safefall uses.

This is the *physics* half of the project in the dm_control sense: what the simulator computes.
Nothing outside this module indexes ``qpos``, ``qvel``, geoms or sensors by number; the
:class:`Humanoid` layout below turns names from the thesis (Table 4.1, Table 2, section 4.2) into
MuJoCo addresses once, at load time.

Choices the thesis leaves open (documented in README, "The model"):

* Physics timestep = 1 / (control_hz * substeps): 5 ms (2 substeps at 100 Hz) in training,
  1 ms at the 1 kHz test rate (reference-facts).
* Newton solver, 50 iterations, pyramidal friction cone, Euler integrator (reference-facts).
* Contact softness: the body geoms' values of MuJoCo's humanoid, ``solref = (0.015, 1)`` and
  ``solimp = (0.9, 0.99, 0.003)``, on every geom, overridable (``env.physics.contact_solref`` /
  ``contact_solimp``); MuJoCo's own defaults (0.02, 1) / (0.9, 0.95, 0.001) change the locked
  baseline's head impact velocity by under 0.2 m/s.
* The "knee" of Table 2 is a 0.07 m sphere on each shin at the knee joint.
* Joint range ends are stiff: ``solreflimit = (0.005, 1)``, ``solimplimit = (0.95, 0.99, 0.001)``
  on every hinge (``env.physics.limit_solref`` / ``limit_solimp``), so a motor at full torque
  holds a joint within 1 deg of its range end (MuJoCo raises the time constant to two physics
  steps, 10 ms, at the 5 ms training step). The humanoid's own soft ends (0.02 s, impedance from
  0) let a 70 Nm knee push 8 deg past its extension end.
* The head carries an accelerometer at its centre (``accel_head``): HIC15 and the peak head
  acceleration (``safefall.simulation.injury``) come from it. It measures specific force, as a crash-test
  dummy's head accelerometer does (1 g at rest, 0 in free fall).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Sequence

import mujoco
import numpy as np

ASSET_DIR = Path(__file__).parent / "assets"
DEFAULT_XML = ASSET_DIR / "exo_humanoid.xml"

#: The 8 actuated joints of the Symbitron+ exoskeleton (Table 4.1), in actuator order.
ACTUATED_JOINTS: tuple[str, ...] = (
    "hip_x_right", "hip_y_right", "knee_right", "ankle_y_right",
    "hip_x_left", "hip_y_left", "knee_left", "ankle_y_left",
)
#: Joints above the pelvis, modelled as a co-contracting pilot (Table 4.1, section 4.1.2).
COCONTRACTED_JOINTS: tuple[str, ...] = (
    "abdomen_x", "abdomen_y", "abdomen_z",
    "shoulder1_right", "shoulder2_right", "elbow_right",
    "shoulder1_left", "shoulder2_left", "elbow_left",
)
#: Joints nobody controls (hip external/internal rotation, ankle inversion/eversion).
PASSIVE_JOINTS: tuple[str, ...] = ("hip_z_right", "ankle_x_right", "hip_z_left", "ankle_x_left")

#: IMU sites (section 4.1.4): lower back, upper back, both shins, both wrists.
IMU_SITES: tuple[str, ...] = (
    "imu_pelvis", "imu_torso", "imu_shin_right", "imu_shin_left",
    "imu_lower_arm_right", "imu_lower_arm_left",
)


@dataclass(frozen=True)
class BodyPart:
    """One row of Table 2: a body part, the geoms that make its surface, and its reward weights.

    ``impact_weight`` is w_F of Eq. 4.4; ``energy_weight`` is w_E of Eq. 4.5 and applies to the
    MuJoCo bodies in ``bodies`` (rows marked * in Table 2 share a rigid body with the row above).
    """

    name: str
    geoms: tuple[str, ...]
    bodies: tuple[str, ...]
    impact_weight: float
    energy_weight: float


#: Table 2, head first, in the order the thesis's bar charts use (Figure 5.3).
BODY_PARTS: tuple[BodyPart, ...] = (
    BodyPart("head", ("head",), ("head",), 100.0, 25.0),
    BodyPart("torso", ("torso",), ("torso",), 20.0, 25.0),
    BodyPart("upper_waist", ("uwaist",), (), 20.0, 25.0),
    BodyPart("lower_waist", ("waist_lower",), ("waist_lower",), 20.0, 15.0),
    BodyPart("pelvis", ("butt",), ("pelvis",), 2.0, 10.0),
    BodyPart("thigh", ("thigh_right", "thigh_left"), ("thigh_right", "thigh_left"), 10.0, 5.0),
    BodyPart("upper_arm", ("upper_arm_right", "upper_arm_left"),
             ("upper_arm_right", "upper_arm_left"), 10.0, 5.0),
    BodyPart("knee", ("knee_right", "knee_left"), ("shin_right", "shin_left"), 2.0, 3.0),
    BodyPart("shin", ("shin_right", "shin_left"), (), 5.0, 3.0),
    BodyPart("lower_arm", ("lower_arm_right", "lower_arm_left"),
             ("lower_arm_right", "lower_arm_left"), 5.0, 3.0),
    BodyPart("hand", ("hand_right", "hand_left"), ("hand_right", "hand_left"), 2.0, 3.0),
    BodyPart("foot", ("foot1_right", "foot2_right", "foot1_left", "foot2_left"),
             ("foot_right", "foot_left"), 0.1, 0.2),
)
PART_NAMES: tuple[str, ...] = tuple(p.name for p in BODY_PARTS)

#: The four impact categories of section 5.1, by consequence of an impact. Feet are in none:
#: they stand on the floor from the start. Hands count with the lower arms (distal limbs).
IMPACT_CATEGORIES: dict[str, tuple[str, ...]] = {
    "head": ("head",),
    "torso_waist": ("torso", "upper_waist", "lower_waist"),
    "pelvis_thighs_upper_arms": ("pelvis", "thigh", "upper_arm"),
    "shins_knees_lower_arms": ("shin", "knee", "lower_arm", "hand"),
}


#: Stiffness (Nm/rad) and damping (Nms/rad) of a joint "held" by the pilot's co-contraction
#: (Table 4.1) and, on the actuated joints, of the locked baseline (section 4.2: "similar to the
#: used upper body stiffness and damping values"). The one place these numbers are written.
HOLD_STIFFNESS: float = 75.0
HOLD_DAMPING: float = 2.5


@dataclass
class PhysicsConfig:
    """What the simulator needs beyond the MJCF (``env.physics``); the timestep is the env's
    (1 / (control_hz * substeps)). Hydra's structured config and the loader's input in one."""

    solver_iterations: int = 50  # Newton iterations per step (reference-facts)
    contact_solref: list[float] = field(default_factory=lambda: [0.015, 1.0])  # MuJoCo solref (timeconst, dampratio) of every geom
    contact_solimp: list[float] = field(default_factory=lambda: [0.9, 0.99, 0.003, 0.5, 2.0])  # MuJoCo solimp of every geom
    limit_solref: list[float] = field(default_factory=lambda: [0.005, 1.0])  # joint range ends (solreflimit): stiff, see the module docstring
    limit_solimp: list[float] = field(default_factory=lambda: [0.95, 0.99, 0.001, 0.5, 2.0])  # joint range ends (solimplimit)
    cocontraction_stiffness: float = HOLD_STIFFNESS  # upper-body co-contraction, Nm/rad (Table 4.1; Lee & Ashton-Miller)
    cocontraction_damping: float = HOLD_DAMPING  # upper-body co-contraction, Nms/rad


def load_model(physics: PhysicsConfig | None = None, timestep_s: float = 0.005,
               xml_path: Path | str = DEFAULT_XML) -> mujoco.MjModel:
    """Compile the MJCF and apply the configurable physics (timestep, solver, contact and joint-limit
    softness, co-contraction)."""
    physics = physics or PhysicsConfig()
    if timestep_s <= 0:
        raise ValueError(f"physics timestep must be positive, got {timestep_s} s")
    path = Path(xml_path)
    if not path.is_file():
        raise FileNotFoundError(f"MJCF model not found: {path}")
    model = mujoco.MjModel.from_xml_path(str(path))
    model.opt.timestep = timestep_s
    model.opt.iterations = physics.solver_iterations
    for name in ("contact", "limit"):
        solref = np.asarray(getattr(physics, f"{name}_solref"), dtype=float)
        solimp = np.asarray(getattr(physics, f"{name}_solimp"), dtype=float)
        if solref.shape != (2,) or solimp.shape != (5,):
            raise ValueError(f"{name}_solref needs 2 numbers and {name}_solimp 5 (MuJoCo's solref/solimp), "
                             f"got {list(solref)} and {list(solimp)}")
    model.geom_solref[:] = physics.contact_solref
    model.geom_solimp[:] = physics.contact_solimp
    humanoid = Humanoid(model)
    model.jnt_solref[humanoid.hinge_jnt] = physics.limit_solref
    model.jnt_solimp[humanoid.hinge_jnt] = physics.limit_solimp
    model.jnt_stiffness[humanoid.cocontracted_jnt] = physics.cocontraction_stiffness
    model.dof_damping[humanoid.cocontracted_dof] = physics.cocontraction_damping
    return model


class Humanoid:
    """Named groups of one compiled model: MuJoCo addresses for every name the thesis uses.

    Built once per model; everything here is an index array, so readers cost one numpy gather.
    """

    def __init__(self, model: mujoco.MjModel):
        self.model = model
        jid = lambda n: mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, n)  # noqa: E731
        self.actuated_jnt = np.array([jid(n) for n in ACTUATED_JOINTS])
        self.cocontracted_jnt = np.array([jid(n) for n in COCONTRACTED_JOINTS])
        self.actuated_qpos = model.jnt_qposadr[self.actuated_jnt]
        self.actuated_dof = model.jnt_dofadr[self.actuated_jnt]
        self.cocontracted_qpos = model.jnt_qposadr[self.cocontracted_jnt]
        self.cocontracted_dof = model.jnt_dofadr[self.cocontracted_jnt]
        self.hinge_jnt = np.array([j for j in range(model.njnt) if model.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE])
        self.floor_geom = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "floor")
        self.head_geom = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "head")
        self.torso_body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "torso")
        head_accel = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SENSOR, "accel_head")
        self.head_accel = np.arange(model.sensor_adr[head_accel], model.sensor_adr[head_accel] + 3)
        # geom id -> Table 2 part index (-1: not a Table 2 part)
        self.geom_part = np.full(model.ngeom, -1, dtype=np.int64)
        for i, part in enumerate(BODY_PARTS):
            for g in part.geoms:
                gid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, g)
                if gid < 0:
                    raise ValueError(f"Table 2 part {part.name!r} names geom {g!r}, which the model lacks")
                self.geom_part[gid] = i
        # (geom1, geom2) -> part touching the floor in that pair (-1: not a floor contact on a part)
        self._pair_part = np.full((model.ngeom, model.ngeom), -1, dtype=np.int64)
        self._pair_other = np.full((model.ngeom, model.ngeom), -1, dtype=np.int64)
        for g in np.flatnonzero(self.geom_part >= 0):
            for a, b in ((self.floor_geom, g), (g, self.floor_geom)):
                self._pair_part[a, b] = self.geom_part[g]
                self._pair_other[a, b] = g
        self.impact_weights = np.array([p.impact_weight for p in BODY_PARTS])
        # per-MuJoCo-body kinetic-energy weight w_E (Eq. 4.5); bodies not in Table 2 weigh 0
        self.body_energy_weight = np.zeros(model.nbody)
        for part in BODY_PARTS:
            for b in part.bodies:
                self.body_energy_weight[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, b)] = part.energy_weight
        w = model.body_mass * self.body_energy_weight
        self.com_weights = w / w.sum()
        self.part_geoms = [np.array([mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, g) for g in p.geoms])
                           for p in BODY_PARTS]
        self.gear = model.actuator_gear[:, 0].copy()  # peak torque of each motor (Nm), Table 4.1
        if model.nu != len(ACTUATED_JOINTS) or not np.array_equal(model.actuator_trnid[:, 0], self.actuated_jnt):
            raise ValueError("the model's actuators must drive ACTUATED_JOINTS in that order")
        self.sensor_slices = self._sensor_slices()

    def _sensor_slices(self) -> dict[str, np.ndarray]:
        """Indices into ``sensordata`` per IMU quantity, each IMU's 3 axes in IMU_SITES order."""
        m = self.model
        out = {}
        for quantity, prefix in (("accel", "accel_"), ("gyro", "gyro_"), ("velocity", "vel_")):
            idx = []
            for site in IMU_SITES:
                sid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SENSOR, prefix + site.removeprefix("imu_"))
                adr = m.sensor_adr[sid]
                idx.extend(range(adr, adr + 3))
            out[quantity] = np.array(idx)
        out["all"] = np.concatenate([out["accel"], out["gyro"], out["velocity"]])
        self.imu_site = np.array([mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, s) for s in IMU_SITES])
        return out

    @cached_property
    def joint_ranges(self) -> dict[str, tuple[float, float]]:
        """Every hinge's range in radians, by joint name."""
        m = self.model
        return {m.joint(j).name: (float(m.jnt_range[j, 0]), float(m.jnt_range[j, 1])) for j in self.hinge_jnt}

    def qpos_address(self, joint: str) -> int:
        return int(self.model.jnt_qposadr[mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_JOINT, joint)])

    # ---- readers (dm_control style): what the task side may look at --------------------------
    def head_height(self, data: mujoco.MjData) -> float:
        return float(data.geom_xpos[self.head_geom, 2])

    def head_acceleration_g(self, data: mujoco.MjData) -> float:
        """Magnitude of the head accelerometer's reading, in g (specific force: 1 at rest)."""
        a = data.sensordata[self.head_accel]
        return float(np.sqrt(a @ a) / -self.model.opt.gravity[2])

    @cached_property
    def actuated_ranges(self) -> np.ndarray:
        """[8, 2] range ends of the actuated joints (rad), in actuator order."""
        return self.model.jnt_range[self.actuated_jnt].copy()

    def torso_cos_tilt(self, data: mujoco.MjData) -> float:
        """Cosine of the torso's tilt from vertical: the world z of its body z-axis (the torso
        frame is world-aligned in the standing pose), 1 upright, 0 lying flat."""
        return float(data.xmat[self.torso_body, 8])

    def weighted_com_height(self, data: mujoco.MjData) -> float:
        """p_k of Eq. 4.5: body heights weighted by mass times w_E, normalised.

        The weights are fixed at load time: ``mj_setTotalmass`` scales every mass by one factor,
        which the normalisation cancels."""
        return float(self.com_weights @ data.xipos[:, 2])

    def part_heights(self, data: mujoco.MjData) -> np.ndarray:
        """Lowest centre height of each Table 2 part's geoms (m), for plots and evaluation."""
        z = data.geom_xpos[:, 2]
        return np.array([z[ids].min() for ids in self.part_geoms])

    def imu_gravity(self, data: mujoco.MjData) -> np.ndarray:
        """Gravity vector in each IMU's frame (m/s^2): R^T g with g = (0, 0, -g)."""
        g = self.model.opt.gravity[2]
        return (data.site_xmat[self.imu_site].reshape(-1, 3, 3)[:, 2, :] * g).reshape(-1)

    def floor_contacts(self, data: mujoco.MjData) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Floor contacts on Table 2 parts: (contact indices, part indices, geom ids), vectorised."""
        if data.ncon == 0:
            empty = np.zeros(0, dtype=np.int64)
            return empty, empty, empty
        geom = data.contact.geom
        part = self._pair_part[geom[:, 0], geom[:, 1]]
        keep = np.flatnonzero(part >= 0)
        return keep, part[keep], self._pair_other[geom[keep, 0], geom[keep, 1]]

    def normal_force(self, data: mujoco.MjData, contact: int, buf: np.ndarray) -> float:
        """Normal force of one contact (N), from MuJoCo's constraint solution."""
        mujoco.mj_contactForce(self.model, data, contact, buf)
        return float(buf[0])


def joint_ranges_deg(names: Sequence[str]) -> dict[str, tuple[float, float]]:
    """Ranges in degrees of the named joints of the default model (for fall sampling and validation)."""
    ranges = default_humanoid().joint_ranges
    unknown = [n for n in names if n not in ranges]
    if unknown:
        raise KeyError(f"unknown joints {unknown}; valid: {sorted(ranges)}")
    return {n: (float(np.degrees(ranges[n][0])), float(np.degrees(ranges[n][1]))) for n in names}


_DEFAULT: Humanoid | None = None


def default_humanoid() -> Humanoid:
    global _DEFAULT
    if _DEFAULT is None:
        _DEFAULT = Humanoid(load_model())
    return _DEFAULT
