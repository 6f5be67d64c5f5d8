<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>foosball_learning</name>
  <version>0.1.0</version>
  <description>Learning environments (Gymnasium, PettingZoo, vector), the thesis DQN with prioritized replay, imitation (DAgger) and training runs.</description>
  <maintainer email="maintainers@foosball.invalid">Foosball maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>foosball_agents</exec_depend>
  <exec_depend>foosball_core</exec_depend>
  <exec_depend>foosball_evaluation</exec_depend>
  <exec_depend>foosball_sim</exec_depend>
  <exec_depend>python3-gymnasium</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-opencv</exec_depend>
  <exec_depend>python3-pettingzoo</exec_depend>
  <exec_depend>python3-torch</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <exec_depend>python3-yaml</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
