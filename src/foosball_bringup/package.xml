<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>foosball_bringup</name>
  <version>0.1.0</version>
  <description>The foosball command (one module per subcommand) and the launcher of the YAML launch files, with the launch files and parameter files of the simulator and the table.</description>
  <maintainer email="maintainers@foosball.invalid">Foosball maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>foosball_agents</exec_depend>
  <exec_depend>foosball_bag</exec_depend>
  <exec_depend>foosball_bridge</exec_depend>
  <exec_depend>foosball_core</exec_depend>
  <exec_depend>foosball_evaluation</exec_depend>
  <exec_depend>foosball_interfaces</exec_depend>
  <exec_depend>foosball_learning</exec_depend>
  <exec_depend>foosball_sim</exec_depend>
  <exec_depend>foosball_viewer</exec_depend>
  <exec_depend>foosball_vision</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-opencv</exec_depend>
  <exec_depend>python3-yaml</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
