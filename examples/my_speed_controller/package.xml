<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>my_speed_controller</name>
  <version>0.1.0</version>
  <description>
    Example of a user's own speed controller node for the halfev_ros plant: a PI on the
    vehicle speed (vehicle_speed and speed_ref in, current_ref out), tested against the
    plant with the halfev_graph pytest fixture (docs/testing.md in halfev_ros).
  </description>
  <maintainer email="halfev_ros@example.invalid">halfev_ros maintainers</maintainer>
  <license>Apache-2.0</license>

  <buildtool_depend>python3-setuptools</buildtool_depend>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>

  <!-- the plant and the halfev_graph fixture the tests use -->
  <test_depend>halfev_ros</test_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
