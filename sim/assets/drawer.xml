<!-- A drawer in a cabinet at the back of the table. The cabinet (static) opens towards the camera
     (-y); `drawer_slide` is how far the drawer is pulled out, 0 = closed, up to 0.16 m.
     The handle is a horizontal bar 4 cm in front of the drawer front, so a fingertip fits behind it. -->
<!-- @worldbody -->
    <body name="cabinet" pos="{{X}} {{Y}} 0">
      <geom name="cab_left" type="box" pos="-0.125 0 0.065" size="0.01 0.11 0.065" rgba="0.3 0.4 0.55 1"/>
      <geom name="cab_right" type="box" pos="0.125 0 0.065" size="0.01 0.11 0.065" rgba="0.3 0.4 0.55 1"/>
      <geom name="cab_top" type="box" pos="0 0 0.125" size="0.135 0.11 0.01" rgba="0.3 0.4 0.55 1"/>
      <geom name="cab_back" type="box" pos="0 0.1 0.065" size="0.115 0.01 0.055" rgba="0.3 0.4 0.55 1"/>
      <geom name="cab_floor" type="box" pos="0 0 0.005" size="0.115 0.11 0.005" rgba="0.3 0.4 0.55 1"/>
      <body name="drawer" pos="0 0 0">
        <joint name="drawer_slide" type="slide" axis="0 -1 0" range="0 0.16" damping="4"
               frictionloss="0.05"/>
        <geom name="drawer_front" type="box" pos="0 -0.1 0.06" size="0.114 0.01 0.05" mass="0.3"
              rgba="0.9 0.85 0.3 1"/>
        <geom name="drawer_bottom" type="box" pos="0 0 0.016" size="0.108 0.1 0.005" mass="0.2"
              rgba="0.75 0.7 0.25 1"/>
        <geom name="drawer_left" type="box" pos="-0.106 0 0.045" size="0.005 0.1 0.03" mass="0.05"
              rgba="0.75 0.7 0.25 1"/>
        <geom name="drawer_right" type="box" pos="0.106 0 0.045" size="0.005 0.1 0.03" mass="0.05"
              rgba="0.75 0.7 0.25 1"/>
        <geom name="drawer_back" type="box" pos="0 0.095 0.045" size="0.1 0.005 0.03" mass="0.05"
              rgba="0.75 0.7 0.25 1"/>
        <geom name="drawer_stub_l" type="box" pos="-0.05 -0.13 0.07" size="0.006 0.021 0.006"
              mass="0.01" rgba="0.15 0.15 0.15 1"/>
        <geom name="drawer_stub_r" type="box" pos="0.05 -0.13 0.07" size="0.006 0.021 0.006"
              mass="0.01" rgba="0.15 0.15 0.15 1"/>
        <geom name="drawer_handle" type="capsule" fromto="-0.06 -0.155 0.07 0.06 -0.155 0.07"
              size="0.008" mass="0.02" rgba="0.15 0.15 0.15 1"/>
        <site name="drawer_handle" pos="0 -0.155 0.07" size="0.005" group="4"/>
      </body>
    </body>
<!-- @contact -->
    <exclude body1="cabinet" body2="drawer"/>
