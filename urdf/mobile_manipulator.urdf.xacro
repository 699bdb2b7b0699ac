<?xml version="1.0"?>
<!--
  The paper's mobile manipulator: a two-wheeled differential-drive platform carrying a planar
  2R arm. Expanded, this file is the same description as mm_pin.urdf.build_urdf(PaperParams(...))
  (same elements in the same order, same attributes, the same numbers): every argument below is
  a field of mm_pin.params.PaperParams with its Table I default, e.g.

      xacro mobile_manipulator.urdf.xacro mc:=120 d:=0.05

  writes the robot of PaperParams(mc=120, d=0.05). The validation of PaperParams (positive
  masses, lengths and inertias, d >= 0, Ic > mc d^2, Iw <= 2 Im) is not repeated here; run
  mm_pin.check_inertials on the result when passing other values.

  arm:=false gives the platform alone (platform, wheels, P0), as build_urdf(params, arm=False),
  for mounting another arm at (xb, yb, r + deck_thickness + rod_radius).

  To use the macro in another robot, declare <xacro:arg name="standalone" default="false"/>
  before including this file (or pass standalone:=false), then call
  <xacro:mobile_manipulator/> with any of its parameters.
-->
<robot xmlns:xacro="http://www.ros.org/wiki/xacro" name="mobile_manipulator">

  <!-- Table I of the paper, and the arm base of section IV. -->
  <xacro:arg name="r" default="0.075"/>     <!-- wheel radius [m] -->
  <xacro:arg name="b" default="0.171"/>     <!-- half track: P0 to each driving wheel [m] -->
  <xacro:arg name="l1" default="0.4"/>      <!-- length of arm link 1 [m] -->
  <xacro:arg name="l2" default="0.4"/>      <!-- length of arm link 2 [m] -->
  <xacro:arg name="m1" default="4.0"/>      <!-- mass of link 1, a uniform rod [kg] -->
  <xacro:arg name="m2" default="4.0"/>      <!-- mass of link 2, a uniform rod [kg] -->
  <xacro:arg name="mc" default="94.0"/>     <!-- mass of the platform without wheels [kg] -->
  <xacro:arg name="mw" default="5.0"/>      <!-- mass of each driving wheel [kg] -->
  <xacro:arg name="Ic" default="6.609"/>    <!-- platform inertia about the vertical through P0 [kg m^2] -->
  <xacro:arg name="Im" default="0.135"/>    <!-- wheel (with motor) inertia about a diameter [kg m^2] -->
  <xacro:arg name="Iw" default="0.010"/>    <!-- wheel (with motor) inertia about its axle [kg m^2] -->
  <xacro:arg name="d" default="0.0"/>       <!-- P0 forward to the platform's centre of mass [m] -->
  <xacro:arg name="xb" default="0.01"/>     <!-- arm base along the platform's x axis [m] -->
  <xacro:arg name="yb" default="-0.01"/>    <!-- arm base along the platform's y axis [m] -->
  <xacro:arg name="arm" default="true"/>    <!-- false: the platform alone -->
  <xacro:arg name="standalone" default="true"/>  <!-- false: define the macro only -->
  <!-- The arguments as properties (xacro reads them as numbers). -->
  <xacro:property name="r" value="$(arg r)"/>
  <xacro:property name="b" value="$(arg b)"/>
  <xacro:property name="l1" value="$(arg l1)"/>
  <xacro:property name="l2" value="$(arg l2)"/>
  <xacro:property name="m1" value="$(arg m1)"/>
  <xacro:property name="m2" value="$(arg m2)"/>
  <xacro:property name="mc" value="$(arg mc)"/>
  <xacro:property name="mw" value="$(arg mw)"/>
  <xacro:property name="Ic" value="$(arg Ic)"/>
  <xacro:property name="Im" value="$(arg Im)"/>
  <xacro:property name="Iw" value="$(arg Iw)"/>
  <xacro:property name="d" value="$(arg d)"/>
  <xacro:property name="xb" value="$(arg xb)"/>
  <xacro:property name="yb" value="$(arg yb)"/>

  <!--
    Drawing and collision geometry [m], none of which enters the planar dynamics, and the arm
    joints' limit [rad].
  -->
  <xacro:property name="wheel_width" value="0.04"/>
  <xacro:property name="rod_radius" value="0.015"/>
  <xacro:property name="deck_thickness" value="0.06"/>
  <xacro:property name="arm_limit" value="${2.0 * pi}"/>

  <!--
    Every expression below is written exactly as build_urdf evaluates it (same operations in
    the same order: e.g. mc * d**2, not mc * d * d), so that the floating-point results are
    identical, not merely close.
  -->
  <!-- An inertial with a diagonal tensor [kg, m, kg m^2]. -->
  <xacro:macro name="mm_inertial" params="mass x y z ixx iyy izz">
    <inertial>
      <origin xyz="${x} ${y} ${z}" rpy="0 0 0"/>
      <mass value="${mass}"/>
      <inertia ixx="${ixx}" ixy="0" ixz="0" iyy="${iyy}" iyz="0" izz="${izz}"/>
    </inertial>
  </xacro:macro>

  <!-- A visual and a collision of the same shape. -->
  <xacro:macro name="mm_shapes" params="xyz rpy material *geometry">
    <visual>
      <origin xyz="${xyz}" rpy="${rpy}"/>
      <geometry><xacro:insert_block name="geometry"/></geometry>
      <material name="${material}"/>
    </visual>
    <collision>
      <origin xyz="${xyz}" rpy="${rpy}"/>
      <geometry><xacro:insert_block name="geometry"/></geometry>
    </collision>
  </xacro:macro>

  <!-- A driving wheel: a cylinder whose axis (local z) is turned onto the platform's y axis. -->
  <xacro:macro name="mm_wheel" params="side y r mw Im Iw">
    <link name="wheel_${side}">
      <xacro:mm_inertial mass="${mw}" x="0" y="0" z="0" ixx="${Im}" iyy="${Iw}" izz="${Im}"/>
      <xacro:mm_shapes xyz="0 0 0" rpy="${pi / 2} 0 0" material="wheel">
        <cylinder radius="${r}" length="${wheel_width}"/>
      </xacro:mm_shapes>
      <!-- A spoke so that the spinning is visible in the replay. -->
      <visual>
        <origin xyz="0 0 0" rpy="${pi / 2} 0 0"/>
        <geometry><box size="${1.6 * r} ${0.2 * r} ${wheel_width * 1.2}"/></geometry>
        <material name="link1"/>
      </visual>
    </link>
    <joint name="wheel_${side}_joint" type="continuous">
      <parent link="platform"/>
      <child link="wheel_${side}"/>
      <origin xyz="0 ${y} ${r}" rpy="0 0 0"/>
      <axis xyz="0 1 0"/>
    </joint>
  </xacro:macro>

  <!-- Arm link i: a uniform rod of length l and mass m along its own +x, on a revolute joint about +z. -->
  <!-- The drawn radius rho is 15 mm, or half the length for a link shorter than 30 mm (so that
       the moments m rho^2 / 2 and m l^2 / 12 satisfy the triangle inequality); it enters only the
       drawing and the moment about the link's own axis, which the planar dynamics never uses. -->
  <xacro:macro name="mm_rod" params="i length mass parent xyz">
    <xacro:property name="rho" value="${min(rod_radius, 0.5 * length)}"/>
    <link name="link${i}">
      <xacro:mm_inertial mass="${mass}" x="${0.5 * length}" y="0" z="0"
                         ixx="${0.5 * mass * rho**2}" iyy="${mass * length**2 / 12.0}"
                         izz="${mass * length**2 / 12.0}"/>
      <xacro:mm_shapes xyz="${0.5 * length} 0 0" rpy="0 ${pi / 2} 0" material="link${i}">
        <cylinder radius="${rho}" length="${length}"/>
      </xacro:mm_shapes>
    </link>
    <joint name="arm_joint${i}" type="revolute">
      <parent link="${parent}"/>
      <child link="link${i}"/>
      <origin xyz="${xyz}" rpy="0 0 0"/>
      <axis xyz="0 0 1"/>
      <limit lower="${-arm_limit}" upper="${arm_limit}" effort="1000" velocity="100"/>
    </joint>
  </xacro:macro>

  <!-- A massless marker link on a fixed joint. -->
  <xacro:macro name="mm_marker" params="name parent xyz">
    <link name="${name}"/>
    <joint name="${name}_fixed" type="fixed">
      <parent link="${parent}"/>
      <child link="${name}"/>
      <origin xyz="${xyz}" rpy="0 0 0"/>
    </joint>
  </xacro:macro>

  <!--
    The robot. Frames: the platform link's origin is P0 on the ground, x forward, y to the
    left, z up; the wheels sit at y = -b (right) and y = +b (left), height r, spinning about
    +y; the arm base is at (xb, yb) on the deck; both arm joints turn about +z.
  -->
  <xacro:macro name="mobile_manipulator"
               params="r:=^ b:=^ l1:=^ l2:=^ m1:=^ m2:=^ mc:=^ mw:=^ Ic:=^ Im:=^ Iw:=^ d:=^ xb:=^ yb:=^ arm:=true">
    <xacro:property name="arm_z" value="${(r + deck_thickness) + rod_radius}"/>
    <xacro:property name="izz_c" value="${Ic - mc * d**2}"/>

    <material name="platform"><color rgba="0.35 0.45 0.75 1"/></material>
    <material name="wheel"><color rgba="0.12 0.12 0.12 1"/></material>
    <material name="link1"><color rgba="0.95 0.55 0.1 1"/></material>
    <xacro:if value="${arm}">
      <material name="link2"><color rgba="0.2 0.75 0.3 1"/></material>
    </xacro:if>

    <!-- Platform: origin at P0 on the ground; vertical inertia Ic - mc d^2 about its centre of mass. -->
    <link name="platform">
      <xacro:mm_inertial mass="${mc}" x="${d}" y="0" z="${r}" ixx="${0.6 * izz_c}" iyy="${0.6 * izz_c}"
                         izz="${izz_c}"/>
      <xacro:mm_shapes xyz="0 0 ${r + 0.5 * deck_thickness}" rpy="0 0 0" material="platform">
        <box size="${max(2.0 * r + 0.3, 2.0 * math.fabs(xb) + 0.1, 2.0 * d + 0.1)} ${max(2.0 * b - wheel_width - 0.01, 0.05)} ${deck_thickness}"/>
      </xacro:mm_shapes>
    </link>

    <xacro:mm_wheel side="right" y="${-b}" r="${r}" mw="${mw}" Im="${Im}" Iw="${Iw}"/>
    <xacro:mm_wheel side="left" y="${b}" r="${r}" mw="${mw}" Im="${Im}" Iw="${Iw}"/>

    <xacro:if value="${arm}">
      <xacro:mm_rod i="1" length="${l1}" mass="${m1}" parent="platform" xyz="${xb} ${yb} ${arm_z}"/>
      <xacro:mm_rod i="2" length="${l2}" mass="${m2}" parent="link1" xyz="${l1} 0 0"/>
    </xacro:if>

    <!-- Massless marker links for the method's points: P0, the reference point P_r, the end point. -->
    <xacro:mm_marker name="P0" parent="platform" xyz="0 0 0"/>
    <xacro:if value="${arm}">
      <xacro:mm_marker name="P_r" parent="platform" xyz="${math.hypot(l1, l2) + xb} ${yb} ${arm_z}"/>
      <xacro:mm_marker name="end_point" parent="link2" xyz="${l2} 0 0"/>
    </xacro:if>
  </xacro:macro>

  <xacro:if value="$(arg standalone)">
    <xacro:mobile_manipulator arm="$(arg arm)"/>
  </xacro:if>
</robot>
