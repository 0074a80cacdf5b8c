<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>reff_bringup</name>
  <version>0.1.0</version>
  <description>Bring-up of the reff stack: reff_stack, reff_demo, a ros2 launch file mirroring reff_stack, and parameter files for the simulator and for a real robot.</description>
  <maintainer email="dev@reff.invalid">reff developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>reff_policy</exec_depend>
  <exec_depend>reff_sim</exec_depend>
  <exec_depend>reff_reward_ros</exec_depend>
  <exec_depend>reff_ros</exec_depend>
  <exec_depend>reff_reward</exec_depend>
  <exec_depend>reff_bags</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>python3-numpy</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
