<!--
biobalance default robot: the paper's humanoid in the sagittal plane, feet fixed to the floor.

WHAT IS FROM THE SOURCES
  - Bodies: feet, shanks, thighs, pelvis + spine ("trunk") [paper 2.1.1, SPEC 4].
  - Joints: ankle, knee, hip pitch hinges about +y; zero = upright, positive = the limb above
    pitches forward (x forward, z up) [paper 3.1, SPEC 1].
  - Feet do not move: the foot body has no joint, so it is welded to the world [paper 2.1.1].
  - Both legs move together: each leg body below holds BOTH legs (two capsules), and its mass
    and inertia are the sum over both legs, so a joint's torque is the sum over both [SPEC 4].
  - 20 hobby servos: 2 per ankle, 4 per knee, 4 per hip, pitch only [paper 3.1, SPEC 4].

WHAT IS ESTIMATED (the paper gives no masses, inertias or lengths; its came from CAD [paper
2.1.1]). Reasoning, per quantity:
  servo unit      0.055 kg = a standard-size analog hobby servo, 0.045 kg (e.g. Hitec HS-422
                  45.5 g, Futaba S3003 37 g), plus 0.010 kg of series-elastic element (two
                  springs, wire, mounts) [estimate]. Each servo is carried by the segment above
                  the joint it drives (ankle servos on the shank like a calf muscle, knee
                  servos on the thigh, hip servos on the pelvis) [estimate].
  lengths         ankle axis 0.05 m above the floor; shank (ankle->knee) 0.24 m; thigh
                  (knee->hip) 0.24 m; trunk (hip->top of spine) 0.30 m; total height 0.83 m;
                  foot 0.18 m long, ankle 0.05 m in front of the heel; legs 0.12 m apart.
                  [estimate: a small humanoid whose knee carries 4 standard servos per leg
                  needs a thigh of at least ~4 servo lengths, 4 x 0.04 m ~ 0.16 m, plus joints]
  structure       aluminium "lightweight skeleton" [paper abstract]: per leg, shank tube
                  0.10 kg, thigh tube 0.12 kg, foot plate 0.10 kg; pelvis 0.15 kg; spine rod
                  0.10 kg [estimate].
  shanks (both)   per leg: tube 0.10 kg over 0.24 m (centre 0.12 m) + 2 servo units 0.11 kg
                  stacked in the upper shank (centre 0.16 m, block 0.08 x 0.04 m).
                  mass 2 x 0.21 = 0.42 kg; COM z = (0.10*0.12 + 0.11*0.16)/0.21 = 0.141 m.
                  Iyy per leg = 0.10*0.24^2/12 + 0.10*0.021^2 + 0.11*(0.08^2+0.04^2)/12
                  + 0.11*0.019^2 = 0.000637 -> both 0.00127 kg m^2.
                  Ixx adds the legs' lateral offset: 2*(0.000637 + 0.21*0.06^2) = 0.00279.
                  Izz: 2*(0.21*(0.04^2+0.04^2)/12 + 0.21*0.06^2) = 0.00162.
  thighs (both)   per leg: tube 0.12 kg over 0.24 m + 4 servo units 0.22 kg in the middle
                  (block 0.12 x 0.04 m); mass 2 x 0.34 = 0.68 kg; COM z = 0.12 m.
                  Iyy per leg = 0.12*0.24^2/12 + 0.22*(0.12^2+0.04^2)/12 = 0.000869 -> both
                  0.00174. Ixx = 2*(0.000869 + 0.34*0.06^2) = 0.00419.
                  Izz = 2*(0.34*(0.04^2+0.04^2)/12 + 0.34*0.06^2) = 0.00263.
  trunk           pelvis 0.15 kg + 8 hip servo units 0.44 kg = 0.59 kg as a block 0.08 tall,
                  0.08 deep, 0.20 wide, centred 0.04 m above the hip axis; spine rod 0.10 kg
                  from 0.08 m to 0.30 m (centre 0.19 m). mass 0.69 kg ("the mass of the
                  robot's trunk is quite small relative to that of a human's" [paper 2.1.2]).
                  COM z = (0.59*0.04 + 0.10*0.19)/0.69 = 0.0617 m.
                  Iyy = 0.59*(0.08^2+0.08^2)/12 + 0.59*0.0217^2 + 0.10*0.22^2/12
                  + 0.10*0.1283^2 = 0.00296. Ixx = 0.59*(0.08^2+0.20^2)/12 + 0.59*0.0217^2
                  + 0.10*0.22^2/12 + 0.10*0.1283^2 = 0.00461. Izz = 0.59*(0.08^2+0.20^2)/12
                  = 0.00228.
  COM offset      trunk COM 0.010 m in front of the hip axis. The paper says the skeleton
                  "is not symmetric about the vertical" and that every response sways about a
                  positive (forward) equilibrium [paper 5]: a forward COM offset is the
                  simplest asymmetry that produces one. Its sign is inferred from that
                  result; its size (1/8 of the pelvis depth) is a guess.
  feet (both)     2 x 0.10 kg; fixed to the world, so their inertia never enters the dynamics.
Moving mass 1.79 kg; its COM at q = 0 is (0.42*0.191 + 0.68*0.41 + 0.69*0.5917)/1.79
= 0.429 m above the floor, 0.379 m above the ankle axis (MuJoCo's subtree_com agrees); gravity's
toppling stiffness about the ankle m g h = 1.79*9.81*0.379 = 6.65 N m/rad. The trunk's pitch
inertia about the hip axis is 0.00296 + 0.69*(0.010^2 + 0.0617^2) = 0.0056 kg m^2
(`biobalance reproduce` computes all of these from the file it is given).

Joint names are what biobalance looks for: "ankle", "knee", "hip" (see docs/robot.md).
Geoms are for drawing and for contact; inertia comes only from the <inertial> elements.
-->
<mujoco model="biobalance-humanoid-sagittal">
  <compiler angle="radian" inertiafromgeom="false" autolimits="true"/>
  <option timestep="0.001" integrator="RK4" gravity="0 0 -9.81"/>

  <default>
    <geom contype="0" conaffinity="0" rgba="0.7 0.7 0.75 1"/>
    <joint type="hinge" axis="0 1 0" damping="0" armature="0"/>
  </default>

  <worldbody>
    <light pos="0 -1 2" dir="0 1 -1"/>
    <geom name="floor" type="plane" size="1 1 0.01" rgba="0.9 0.9 0.9 1" contype="1" conaffinity="1"/>

    <body name="feet" pos="0 0 0">
      <inertial pos="0.04 0 0.02" mass="0.20" diaginertia="0.0003 0.0009 0.0011"/>
      <geom name="foot_left" type="box" pos="0.04 0.06 0.02" size="0.09 0.035 0.02" contype="1" conaffinity="1"/>
      <geom name="foot_right" type="box" pos="0.04 -0.06 0.02" size="0.09 0.035 0.02" contype="1" conaffinity="1"/>

      <body name="shanks" pos="0 0 0.05">
        <joint name="ankle"/>
        <inertial pos="0 0 0.141" mass="0.42" diaginertia="0.00279 0.00127 0.00162"/>
        <geom name="shank_left" type="capsule" fromto="0 0.06 0 0 0.06 0.24" size="0.018" rgba="0.2 0.4 0.8 1"/>
        <geom name="shank_right" type="capsule" fromto="0 -0.06 0 0 -0.06 0.24" size="0.018" rgba="0.2 0.4 0.8 1"/>

        <body name="thighs" pos="0 0 0.24">
          <joint name="knee"/>
          <inertial pos="0 0 0.12" mass="0.68" diaginertia="0.00419 0.00174 0.00263"/>
          <geom name="thigh_left" type="capsule" fromto="0 0.06 0 0 0.06 0.24" size="0.022" rgba="0.8 0.3 0.3 1"/>
          <geom name="thigh_right" type="capsule" fromto="0 -0.06 0 0 -0.06 0.24" size="0.022" rgba="0.8 0.3 0.3 1"/>

          <body name="trunk" pos="0 0 0.24">
            <joint name="hip"/>
            <inertial pos="0.010 0 0.0617" mass="0.69" diaginertia="0.00461 0.00296 0.00228"/>
            <geom name="pelvis" type="box" pos="0 0 0.04" size="0.04 0.10 0.04" rgba="0.3 0.7 0.3 1"/>
            <geom name="spine" type="capsule" fromto="0 0 0.08 0 0 0.30" size="0.012" rgba="0.3 0.7 0.3 1"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>
