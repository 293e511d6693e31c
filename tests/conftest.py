import os

import pytest

# headless rendering for the tests that draw the mechanism
os.environ.setdefault("MUJOCO_GL", "egl")


# a small arm: tilted axes, an anchor off the body origin, a slide joint, a site as tool
ARM_XML = """<mujoco><worldbody><body name="base" pos="0.1 0 0.2" quat="0.9 0.1 0 0.2">
<body name="l1" pos="0 0 0.3"><joint name="j1" axis="0 0 1" range="-2 2" pos="0.01 0 0"/>
<geom size="0.02"/>
<body name="l2" pos="0.4 0 0" euler="0.3 0 0.1"><joint name="j2" axis="0 1 1" range="-1 1"/>
<geom size="0.02"/>
<body name="l3" pos="0.3 0.1 0"><joint name="j3" type="slide" axis="1 0 0" range="-0.1 0.1"/>
<geom size="0.02"/>
<body name="l4" pos="0.1 0 0.05"><joint name="j4" axis="1 0.2 0" range="-3 3"/>
<geom size="0.02"/><site name="tcp" pos="0.05 0.01 0.02" euler="0.1 0.2 0.3"/>
</body></body></body></body></body></worldbody></mujoco>"""

# a URDF with fixed joints, rpy origins, a continuous and a prismatic joint
ARM_URDF = """<robot name="arm">
<link name="base"/><link name="a"/><link name="b"/><link name="c"/><link name="d"/>
<link name="flange"/><link name="tcp"/>
<joint name="j1" type="revolute"><parent link="base"/><child link="a"/>
 <origin xyz="0 0 0.2" rpy="0 0 0.3"/><axis xyz="0 0 1"/><limit lower="-3" upper="3"/></joint>
<joint name="j2" type="continuous"><parent link="a"/><child link="b"/>
 <origin xyz="0.05 0.1 0" rpy="1.5707963 0 0"/><axis xyz="0 1 0"/></joint>
<joint name="fix" type="fixed"><parent link="b"/><child link="c"/>
 <origin xyz="0.4 0 0" rpy="0 0.2 0"/></joint>
<joint name="j3" type="prismatic"><parent link="c"/><child link="d"/>
 <origin xyz="0 0 0.1"/><axis xyz="1 0 0"/><limit lower="-0.2" upper="0.2"/></joint>
<joint name="j4" type="revolute"><parent link="d"/><child link="flange"/>
 <origin xyz="0.1 0 0" rpy="0.1 0.2 0.3"/><axis xyz="0.6 0 0.8"/>
 <limit lower="-2" upper="2"/></joint>
<joint name="tool" type="fixed"><parent link="flange"/><child link="tcp"/>
 <origin xyz="0.03 0.02 0.08" rpy="0 0 1.0"/></joint>
</robot>"""


@pytest.fixture()
def arm_files(tmp_path):
    """A folder with the two small arms: ``arm.xml`` (MJCF) and ``arm.urdf``."""
    (tmp_path / "arm.xml").write_text(ARM_XML)
    (tmp_path / "arm.urdf").write_text(ARM_URDF)
    return tmp_path
