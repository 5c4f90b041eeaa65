<!-- A minimal scene for installation checks (beed doctor, smoke tests): a falling box and a
     mocap marker under a fixed camera. Shadows and multisampling are off, as in every scene:
     MuJoCo's default quality renders ~50x slower on a software renderer. -->
<mujoco model="check">
  <option timestep="0.002"/>
  <visual>
    <global offwidth="64" offheight="64"/>
    <quality shadowsize="0" offsamples="0"/>
  </visual>
  <worldbody>
    <light pos="0 0 2" dir="0 0 -1"/>
    <geom name="floor" type="plane" size="1 1 0.1" rgba="0.8 0.8 0.8 1"/>
    <camera name="top" pos="0 -0.6 0.6" xyaxes="1 0 0 0 0.7 0.7"/>
    <body name="box" pos="0 0 0.3">
      <freejoint/>
      <geom type="box" size="0.05 0.05 0.05" rgba="0.9 0.2 0.5 1"/>
    </body>
    <body name="marker" mocap="true" pos="-0.2 0 0.05">
      <geom type="sphere" size="0.04" rgba="0.1 0.3 0.9 1" contype="0" conaffinity="0"/>
    </body>
  </worldbody>
</mujoco>
