<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>reassembly</name>
  <version>0.1.0</version>
  <description>Re-assembles closed-loop mechanisms after a design change, and completes the joint states of closed chains (the passive joints of their loops) for robot_state_publisher: a ROS 2 node, a command-line tool and a Rust library.</description>
  <maintainer email="maintainers@reassembly.dev">reassembly maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>reassembly_interfaces</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>tf2_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>

  <export>
    <build_type>ament_cargo</build_type>
  </export>
</package>
