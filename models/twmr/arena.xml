<!--
  The localisation arena (issue 16): the robot of twmr.xml in a walled hall with pillars and a
  crate, a known map for the lidar. Everything here is static world geometry in geom group 1
  (the lidar casts against group 1 only, so it never sees the robot itself); the robot's own
  file is included unchanged.

  Hall interior: x in [-4, 34] m, y in [-4, 10] m (the stair runs x 0 .. 30 m, y 1 .. 7 m over
  60 s; circle, infinity, square and spiral stay within 2.3 m of the origin). Walls 0.6 m
  high, 0.1 m thick. The pillars are placed off every path and not symmetric, so that no
  rotation or shift of the hall looks the same to the lidar; along the long corridor one
  landmark every ~6 m keeps the position along it observable (the end walls are out of the
  12 m range there). models/twmr/arena_map.toml holds the same geometry as a 2-D map for the
  estimator; tests/test_arena.py checks that the two agree and that every trajectory clears
  every obstacle.
-->
<mujoco model="twmr arena">
  <include file="twmr.xml"/>

  <statistic center="15 3 0.1" extent="20"/>

  <visual>
    <headlight diffuse="0.6 0.6 0.6" ambient="0.3 0.3 0.3" specular="0 0 0"/>
    <global azimuth="120" elevation="-35"/>
  </visual>

  <asset>
    <texture type="skybox" builtin="gradient" rgb1="0.3 0.5 0.7" rgb2="0 0 0" width="512" height="3072"/>
    <texture type="2d" name="groundplane" builtin="checker" mark="edge" rgb1="0.2 0.3 0.4"
             rgb2="0.1 0.2 0.3" markrgb="0.8 0.8 0.8" width="300" height="300"/>
    <material name="groundplane" texture="groundplane" texuniform="true" texrepeat="5 5"
              reflectance="0.2"/>
    <material name="wall" rgba="0.75 0.72 0.65 1"/>
    <material name="landmark" rgba="0.85 0.45 0.15 1"/>
  </asset>

  <default>
    <default class="arena">
      <geom group="1" friction="1 0.005 0.0001"/>
      <default class="wall">
        <geom type="box" material="wall"/>
      </default>
      <default class="pillar">
        <geom type="cylinder" size="0.15 0.3" material="landmark"/>
      </default>
    </default>
  </default>

  <worldbody>
    <light pos="15 3 6" dir="0 0 -1" directional="true"/>
    <geom name="floor" size="0 0 0.05" type="plane" material="groundplane" friction="1 0.005 0.0001"/>
    <geom name="wall_south" class="wall" pos="15 -4.05 0.3" size="19.1 0.05 0.3"/>
    <geom name="wall_north" class="wall" pos="15 10.05 0.3" size="19.1 0.05 0.3"/>
    <geom name="wall_west" class="wall" pos="-4.05 3 0.3" size="0.05 7.1 0.3"/>
    <geom name="wall_east" class="wall" pos="34.05 3 0.3" size="0.05 7.1 0.3"/>
    <geom name="pillar_1" class="pillar" pos="-3 3 0.3"/>
    <geom name="pillar_2" class="pillar" pos="3.2 -3 0.3"/>
    <geom name="pillar_3" class="pillar" pos="-2.5 -3.2 0.3"/>
    <geom name="pillar_4" class="pillar" pos="3 4.5 0.3"/>
    <geom name="pillar_5" class="pillar" pos="7 -2 0.3"/>
    <geom name="pillar_6" class="pillar" pos="12 9 0.3"/>
    <geom name="pillar_7" class="pillar" pos="18 -2 0.3"/>
    <geom name="pillar_8" class="pillar" pos="24 9 0.3"/>
    <geom name="pillar_9" class="pillar" pos="30 -2 0.3"/>
    <geom name="crate_1" class="wall" pos="15 -1.5 0.3" size="0.3 0.3 0.3" material="landmark"/>
    <geom name="crate_2" class="wall" pos="27 8.5 0.3" size="0.4 0.25 0.3" material="landmark"/>
  </worldbody>

  <sensor>
    <!-- The IMU's accelerometer (twmr.xml has its gyro, yaw_rate, at the same site). -->
    <accelerometer name="imu_accel" site="axle_center"/>
  </sensor>
</mujoco>
