<mujoco>
  <worldbody>
    <geom name="floor" type="plane" size="5 5 0.1" group="1"/>
    <geom name="w_w" type="box" pos="-2.037 0.011 1.2" size="0.1 2.2 1.2"/>
    <geom name="w_e" type="box" pos="2.013 0.011 1.2" size="0.1 2.2 1.2"/>
    <geom name="w_s" type="box" pos="-0.012 -2.089 1.2" size="2.125 0.1 1.2"/>
    <geom name="w_n" type="box" pos="-0.012 2.111 1.2" size="2.125 0.1 1.2"/>
    <geom name="leg0" type="box" pos="0.143 0.517 0.36" size="0.02 0.02 0.36" rgba="0.6 0.3 0.1 1"/>
    <geom name="leg1" type="box" pos="0.943 0.517 0.36" size="0.02 0.02 0.36" rgba="0.6 0.3 0.1 1"/>
    <geom name="leg2" type="box" pos="0.143 1.137 0.36" size="0.02 0.02 0.36" rgba="0.6 0.3 0.1 1"/>
    <geom name="leg3" type="box" pos="0.943 1.137 0.36" size="0.02 0.02 0.36" rgba="0.6 0.3 0.1 1"/>
    <geom name="shelf" type="box" pos="-1.2345 1.0021 0.61" size="0.3137 0.1211 0.61" euler="0 0 90"/>
    <geom name="crate" type="box" pos="-0.777 -1.013 0.2" size="0.2017 0.1733 0.2" rgba="0.2 0.7 0.2 1"/>
  </worldbody>
</mujoco>
