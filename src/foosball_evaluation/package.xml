<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>foosball_evaluation</name>
  <version>0.1.0</version>
  <description>The thesis metrics, the one seeded game runner, tournaments, experiments, analysis, plots and benchmarks.</description>
  <maintainer email="maintainers@foosball.invalid">Foosball maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>foosball_agents</exec_depend>
  <exec_depend>foosball_core</exec_depend>
  <exec_depend>foosball_sim</exec_depend>
  <exec_depend>foosball_vision</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-opencv</exec_depend>
  <exec_depend>python3-ray</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-torch</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
