<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>slq_mpc</name>
  <version>0.1.0</version>
  <description>Receding-horizon kinematic planning and control of non-holonomic mobile manipulators with Constrained SLQ.</description>
  <maintainer email="slq-mpc@example.com">slq_mpc developers</maintainer>
  <license>BSD-3-Clause</license>

  <depend>rclpy</depend>
  <depend>std_msgs</depend>
  <depend>geometry_msgs</depend>
  <depend>nav_msgs</depend>
  <depend>sensor_msgs</depend>
  <depend>diagnostic_msgs</depend>
  <depend>visualization_msgs</depend>
  <depend>rosgraph_msgs</depend>
  <depend>builtin_interfaces</depend>
  <depend>std_srvs</depend>
  <depend>lifecycle_msgs</depend>

  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>urdfdom_py</exec_depend>
  <!-- pip keys of rosdistro's rosdep/python.yaml -->
  <exec_depend>casadi-pip</exec_depend>
  <exec_depend>python3-pybullet-pip</exec_depend>
  <!-- mcap (the bag writer and reader) has no rosdep key: pip install mcap, or
       pip install -e . which installs it -->
  <!-- optional, no rosdep key: foxglove-sdk (the live view, pip extra "viz"; rosdistro's
       foxglove-sdk entry releases the C++ foxglove_bridge, not the Python SDK) -->

  <test_depend>python3-pytest</test_depend>
  <test_depend>ament_flake8</test_depend>
  <test_depend>pinocchio</test_depend>
  <!-- example-robot-data (the TIAGo and Panda descriptions, pip extra "robots") has no
       rosdep key for Jazzy: pip install example-robot-data -->
  <test_depend>mcap-ros2-support</test_depend>
  <test_depend>python3-websockets</test_depend>
  <test_depend>python3-protobuf</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
