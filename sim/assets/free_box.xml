<!-- A loose box resting on the table (blocks, distractor towers). Its freejoint has the body's name. -->
<!-- @worldbody -->
    <body name="{{NAME}}" pos="{{X}} {{Y}} {{HZ}}">
      <freejoint name="{{NAME}}"/>
      <geom name="{{NAME}}" type="box" size="{{HX}} {{HY}} {{HZ}}" mass="{{MASS}}" rgba="{{RGBA}}"/>
    </body>
