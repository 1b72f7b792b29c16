"""Head injury measures (safefall.simulation.injury): HIC15 and peak head acceleration."""

import mujoco
import numpy as np
import pytest

from safefall.simulation.injury import hic

DROP = """
<mujoco>
  <option timestep="{dt}" gravity="0 0 -9.81"/>
  <worldbody>
    <geom name="floor" type="plane" size="0 0 .05" condim="1" solref="-{k} 0" solimp="0.9999 0.9999 0.001"/>
    <body name="head" pos="0 0 {z0}">
      <freejoint/>
      <geom type="sphere" size="0.09" mass="4.5" condim="1" solref="-{k} 0" solimp="0.9999 0.9999 0.001"/>
      <site name="centre"/>
    </body>
  </worldbody>
  <sensor><accelerometer name="a" site="centre"/></sensor>
</mujoco>
"""


def test_hic_of_a_square_pulse_is_its_duration_times_its_level_to_the_2_5():
    a = np.zeros(100)
    a[20:30] = 80.0  # 80 g for 10 ms at 1 kHz
    assert hic(a, 1e-3) == pytest.approx(0.010 * 80.0 ** 2.5)


def test_hic15_windows_a_long_pulse_to_15_ms():
    a = np.full(60, 50.0)  # 50 g for 60 ms
    assert hic(a, 1e-3) == pytest.approx(0.015 * 50.0 ** 2.5)


def test_a_rigid_drop_gives_the_hic_of_its_analytic_pulse():
    """A 4.5 kg head dropped 1 m onto a linear-spring floor (MuJoCo's solref = (-k, 0): contact
    acceleration k x penetration) decelerates in a half sine: peak v0 sqrt(k), duration pi / sqrt(k).
    HIC of the simulated accelerometer at 1 kHz equals that pulse's HIC within 10 %."""
    dt, k, drop = 1e-3, 1.0e5, 1.0
    m = mujoco.MjModel.from_xml_string(DROP.format(dt=dt, k=k, z0=0.09 + drop))
    d = mujoco.MjData(m)
    accel = []
    for _ in range(int(0.6 / dt)):
        mujoco.mj_step(m, d)
        accel.append(np.linalg.norm(d.sensordata[:3]) / 9.81)
    simulated = hic(np.array(accel), dt)
    v0, w = np.sqrt(2 * 9.81 * drop), np.sqrt(k)
    fine = 1e-5
    t = np.arange(0.0, np.pi / w, fine)
    analytic = hic(v0 * w * np.sin(w * t) / 9.81, fine)
    assert max(accel) == pytest.approx(v0 * w / 9.81, rel=0.1)
    assert simulated == pytest.approx(analytic, rel=0.1)
