<!-- The shared tabletop: table, lights, fixed camera `front`, and the slots that the gripper and
     each domain's fragments fill (double-brace placeholders, filled by sim::scene).
     Shadows and multisampling are off: MuJoCo's default quality renders ~50x slower on llvmpipe.
     The offscreen buffer matches the image size so nothing larger is ever allocated. -->
<mujoco model="{{MODEL}}">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="{{TIMESTEP}}" integrator="implicitfast"/>
  <visual>
    <global offwidth="{{WIDTH}}" offheight="{{HEIGHT}}"/>
    <quality shadowsize="0" offsamples="0"/>
    <headlight ambient="0.35 0.35 0.35" diffuse="0.5 0.5 0.5" specular="0 0 0"/>
  </visual>
  <default>
    <geom friction="1 0.005 0.0001" solref="0.01 1"/>
  </default>
  <worldbody>
    <light pos="0 -0.3 1.2" dir="0 0.25 -1" diffuse="0.5 0.5 0.5" specular="0 0 0" castshadow="false"/>
    <geom name="floor" type="plane" pos="0 0 -0.7" size="2 2 0.1" rgba="0.3 0.32 0.36 1"
          contype="0" conaffinity="0"/>
    <!-- Table top surface at z = 0. -->
    <geom name="table" type="box" pos="0 0.06 -0.02" size="0.5 0.45 0.02" rgba="0.82 0.8 0.74 1"/>
    <!-- Looks at (0, 0.05, 0.02) from the front, steeply from above (57°), so the whole workspace fills the frame. -->
    <camera name="front" pos="0 -0.36 0.66" xyaxes="1 0 0 0 0.842 0.539" fovy="45"/>
{{WORLDBODY}}
  </worldbody>
  <contact>
{{CONTACT}}
  </contact>
  <equality>
{{EQUALITY}}
  </equality>
  <actuator>
{{ACTUATOR}}
  </actuator>
</mujoco>
