<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>rcas_bringup</name>
  <version>0.1.0</version>
  <description>RCAS entry script, bag replay, field-test scenario generator and the field-test job.</description>
  <maintainer email="rcas-dev@example.org">RCAS developers</maintainer>
  <license>Apache-2.0</license>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcas_msgs</exec_depend>
  <exec_depend>rcas_common</exec_depend>
  <exec_depend>rcas_estimator</exec_depend>
  <exec_depend>rcas_braking</exec_depend>
  <exec_depend>rcas_v2x_bridge</exec_depend>
  <exec_depend>rcas_collision</exec_depend>
  <exec_depend>rcas_sim</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <test_depend>python3-pytest</test_depend>
  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
