"""The exoskeleton humanoid of Table 4.1 and reference-facts."""

import mujoco
import numpy as np
import pytest

from safefall.simulation.model import (ACTUATED_JOINTS, BODY_PARTS, COCONTRACTED_JOINTS, IMPACT_CATEGORIES, PART_NAMES,
                            PASSIVE_JOINTS, Humanoid, PhysicsConfig, joint_ranges_deg, load_model)


@pytest.fixture(scope="module")
def model():
    return load_model()


def test_model_has_21_hinges_and_a_free_root_on_the_pelvis(model):
    types = [model.jnt_type[j] for j in range(model.njnt)]
    assert types.count(mujoco.mjtJoint.mjJNT_FREE) == 1
    assert types.count(mujoco.mjtJoint.mjJNT_HINGE) == 21
    assert model.body(model.jnt_bodyid[0]).name == "pelvis"


def test_eight_motors_with_gear_equal_to_peak_torque(model):
    peak = {"hip_x": 100.0, "hip_y": 70.0, "knee": 70.0, "ankle_y": 100.0}
    assert model.nu == 8
    for a in range(model.nu):
        joint = model.joint(model.actuator_trnid[a, 0]).name
        assert joint == ACTUATED_JOINTS[a]
        assert model.actuator_gear[a, 0] == peak[joint.rsplit("_", 1)[0]]
        np.testing.assert_array_equal(model.actuator_ctrlrange[a], [-1.0, 1.0])


def test_joint_groups_cover_every_hinge_once(model):
    groups = ACTUATED_JOINTS + COCONTRACTED_JOINTS + PASSIVE_JOINTS
    hinges = {model.joint(j).name for j in range(model.njnt) if model.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE}
    assert len(groups) == len(set(groups)) == 21
    assert set(groups) == hinges


def test_cocontracted_joints_are_stiff_springs(model):
    h = Humanoid(model)
    np.testing.assert_allclose(model.jnt_stiffness[h.cocontracted_jnt], 75.0)
    np.testing.assert_allclose(model.dof_damping[h.cocontracted_dof], 2.5)


def test_cocontraction_gains_are_configurable():
    m = load_model(PhysicsConfig(cocontraction_stiffness=10.0, cocontraction_damping=1.0))
    h = Humanoid(m)
    np.testing.assert_allclose(m.jnt_stiffness[h.cocontracted_jnt], 10.0)
    np.testing.assert_allclose(m.dof_damping[h.cocontracted_dof], 1.0)


def test_passive_joint_springs_follow_reference_facts(model):
    stiff = {n: model.jnt_stiffness[model.joint(n).id] for n in ACTUATED_JOINTS + PASSIVE_JOINTS}
    damp = {n: model.dof_damping[model.jnt_dofadr[model.joint(n).id]] for n in PASSIVE_JOINTS}
    assert stiff["hip_z_right"] == 10 and damp["hip_z_right"] == 5
    assert stiff["hip_x_left"] == 10 and stiff["hip_y_left"] == 20
    assert stiff["knee_right"] == 1 and stiff["ankle_y_right"] == 4 and stiff["ankle_x_left"] == 1


def test_joint_ranges_in_degrees():
    r = joint_ranges_deg(["hip_y_right", "knee_left", "shoulder1_right", "shoulder1_left", "elbow_right", "abdomen_y"])
    assert r["hip_y_right"] == pytest.approx((-120, 20))
    assert r["knee_left"] == pytest.approx((-160, -2))
    assert r["shoulder1_right"] == pytest.approx((-85, 60))
    assert r["shoulder1_left"] == pytest.approx((-60, 85))
    assert r["elbow_right"] == pytest.approx((-90, 50))
    assert r["abdomen_y"] == pytest.approx((-30, 75))


def test_table2_parts_and_weights(model):
    weights = {p.name: (p.impact_weight, p.energy_weight) for p in BODY_PARTS}
    assert PART_NAMES[0] == "head" and len(PART_NAMES) == 12
    assert weights["head"] == (100, 25) and weights["pelvis"] == (2, 10) and weights["foot"] == (0.1, 0.2)
    h = Humanoid(model)
    knee = model.geom("knee_right")
    assert knee.type == mujoco.mjtGeom.mjGEOM_SPHERE and knee.size[0] == pytest.approx(0.07)
    assert h.geom_part[model.geom("uwaist").id] == PART_NAMES.index("upper_waist")


def test_impact_categories_partition_the_parts_except_feet():
    listed = [p for parts in IMPACT_CATEGORIES.values() for p in parts]
    assert len(listed) == len(set(listed))
    assert set(listed) == set(PART_NAMES) - {"foot"}
    assert list(IMPACT_CATEGORIES) == ["head", "torso_waist", "pelvis_thighs_upper_arms", "shins_knees_lower_arms"]


def test_physics_options_are_applied():
    m = load_model(PhysicsConfig(contact_solref=[0.02, 1.0], limit_solref=[0.008, 1.0]), timestep_s=0.001)
    assert m.opt.timestep == 0.001 and m.opt.iterations == 50
    assert m.opt.solver == mujoco.mjtSolver.mjSOL_NEWTON and m.opt.cone == mujoco.mjtCone.mjCONE_PYRAMIDAL
    np.testing.assert_allclose(m.geom_solref[:, 0], 0.02)
    np.testing.assert_allclose(m.jnt_solref[Humanoid(m).hinge_jnt, 0], 0.008)


def test_a_malformed_softness_names_the_key():
    with pytest.raises(ValueError, match="limit_solimp needs 2 numbers and|limit_solref needs 2 numbers"):
        load_model(PhysicsConfig(limit_solref=[0.01]))


def test_floor_has_friction_and_body_geoms_do_not(model):
    assert model.geom("floor").condim == 3
    assert model.geom("head").condim == 1
