<!-- A two-finger parallel gripper. The hand is a free body welded to the mocap body `mocap`
     (the controller moves the mocap; the weld drags the hand and lets contacts push back).
     The hand origin is the point between the fingertips, so the gripper position in the state
     is where it touches things. Gravity compensation keeps the hand from sagging under the weld. -->
<!-- @worldbody -->
    <body name="mocap" mocap="true" pos="{{X}} {{Y}} {{Z}}"/>
    <body name="hand" pos="{{X}} {{Y}} {{Z}}" gravcomp="1">
      <freejoint name="hand"/>
      <inertial pos="0 0 0.05" mass="0.5" diaginertia="0.002 0.002 0.002"/>
      <geom name="palm" type="box" pos="0 0 0.062" size="0.05 0.016 0.012" rgba="0.2 0.2 0.24 1"/>
      <!-- A visual-only forearm, so the gripper reads as a robot from the camera. -->
      <geom name="forearm" type="cylinder" pos="0 0 0.19" size="0.018 0.115"
            rgba="0.55 0.55 0.6 1" contype="0" conaffinity="0"/>
      <body name="finger_l" pos="-0.012 0 0" gravcomp="1">
        <joint name="finger_l" type="slide" axis="-1 0 0" range="0 0.03" damping="2"/>
        <geom name="finger_l" type="box" pos="0 0 0.026" size="0.006 0.012 0.026" mass="0.05"
              friction="1.5 0.005 0.0001" rgba="0.1 0.1 0.1 1"/>
      </body>
      <body name="finger_r" pos="0.012 0 0" gravcomp="1">
        <joint name="finger_r" type="slide" axis="1 0 0" range="0 0.03" damping="2"/>
        <geom name="finger_r" type="box" pos="0 0 0.026" size="0.006 0.012 0.026" mass="0.05"
              friction="1.5 0.005 0.0001" rgba="0.1 0.1 0.1 1"/>
      </body>
    </body>
<!-- @equality -->
    <weld name="grip" body1="mocap" body2="hand" solref="0.01 1"/>
<!-- @actuator -->
    <position name="finger_l" joint="finger_l" kp="300" ctrlrange="0 0.03"/>
    <position name="finger_r" joint="finger_r" kp="300" ctrlrange="0 0.03"/>
