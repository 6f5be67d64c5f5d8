<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>foosball_bag</name>
  <version>0.1.0</version>
  <description>rosbag2 (MCAP) bags of the foosball topics: recorder_node, the reader and its checks, recovery and replay. Needs foosball_core only.</description>
  <maintainer email="maintainers@foosball.invalid">Foosball maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>foosball_core</exec_depend>
  <exec_depend>foosball_interfaces</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <!-- rosbag2 bags (MCAP): written with the mcap library's writer (CRCs, chunks closed by
       time) behind rosbags' rosbag2 writer, read with rosbags and checked with mcap
       (requirements.lock). -->
  <exec_depend>python3-mcap</exec_depend>
  <exec_depend>python3-rosbags</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
