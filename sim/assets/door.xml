<!-- A hinged door standing on the table, hinge post at ({{X}}, {{Y}}), the panel extending 0.2 m
     along +x. Positive `door_hinge` angles swing the free end away from the camera (pushed in),
     negative ones towards it (pulled by the handle). The handle is a vertical bar 5 cm in front of
     the panel near its free end, with room for a fingertip behind it. -->
<!-- @worldbody -->
    <body name="door_frame" pos="{{X}} {{Y}} 0">
      <geom name="door_post" type="cylinder" pos="0 0 0.1" size="0.018 0.1" rgba="0.35 0.22 0.12 1"/>
      <geom name="door_base" type="box" pos="0 0 0.004" size="0.03 0.03 0.004" rgba="0.35 0.22 0.12 1"/>
      <body name="door" pos="0 0 0">
        <joint name="door_hinge" type="hinge" axis="0 0 1" range="-1.3 1.3" damping="0.3"
               frictionloss="0.02" armature="0.01"/>
        <geom name="door_panel" type="box" pos="0.115 0 0.095" size="0.095 0.012 0.085" mass="0.5"
              rgba="0.85 0.5 0.15 1"/>
        <geom name="door_stub_lo" type="box" pos="0.17 -0.035 0.06" size="0.006 0.025 0.006"
              mass="0.01" rgba="0.2 0.2 0.2 1"/>
        <geom name="door_stub_hi" type="box" pos="0.17 -0.035 0.14" size="0.006 0.025 0.006"
              mass="0.01" rgba="0.2 0.2 0.2 1"/>
        <geom name="door_handle" type="capsule" fromto="0.17 -0.058 0.055 0.17 -0.058 0.145"
              size="0.008" mass="0.02" rgba="0.15 0.15 0.15 1"/>
        <site name="door_handle" pos="0.17 -0.058 0.1" size="0.005" group="4"/>
      </body>
    </body>
<!-- @contact -->
    <exclude body1="door_frame" body2="door"/>
