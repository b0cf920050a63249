<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>halfev_ros</name>
  <version>0.1.0</version>
  <description>
    Simulation of an electric vehicle's drive ECU (BLDC in-wheel motor, inverter,
    Pacejka tire, chassis) whose control loops are closed over ROS 2 topics.
  </description>
  <maintainer email="halfev_ros@example.invalid">halfev_ros maintainers</maintainer>
  <license>Apache-2.0</license>

  <!-- setup.py builds the package (colcon or pip) -->
  <buildtool_depend>python3-setuptools</buildtool_depend>

  <!-- ROS packages: every one halfev_ros/ imports (test/test_package.py checks the list
       against the imports). geometry_msgs and builtin_interfaces are also read as .msg files
       for the full message definitions stored in bags (nav_msgs/Odometry, stamps). -->
  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>lifecycle_msgs</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>ament_index_python</exec_depend>

  <!-- Python libraries by their rosdep keys, as found in ros/rosdistro's rosdep/python.yaml
       and rosdep/base.yaml (snapshot of 2026-08-22). -->
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-numba</exec_depend>
  <!-- pip-installed keys: mcap-ros2-support (it brings mcap, zstandard and lz4 with it)
       and rosbags have no distribution package, rosdep installs them with pip. -->
  <exec_depend>mcap-ros2-support</exec_depend>
  <exec_depend>python3-rosbags-pip</exec_depend>
  <!-- NO rosdep key exists for the following libraries (neither a system package key nor
       a -pip key in rosdep/python.yaml or base.yaml). They are listed under the names such
       keys would have, so the dependency is visible; rosdep must skip them (its skip-keys
       option, the full command is in README.md, "In a ROS 2 workspace") and pip installs
       them from requirements.txt. mcap, zstandard, lz4: MCAP bags and their chunk
       compression; dask, distributed, pyarrow: the cluster and results table of
       halfev-sweep; foxglove-sdk: the live view in Foxglove; pytest-xdist: `make test` on
       every core (test_depend below). SKIP-KEYS: python3-mcap python3-zstandard
       python3-lz4 python3-dask python3-distributed python3-pyarrow python3-foxglove-sdk
       python3-pytest-xdist -->
  <exec_depend>python3-mcap</exec_depend>
  <exec_depend>python3-zstandard</exec_depend>
  <exec_depend>python3-lz4</exec_depend>
  <exec_depend>python3-dask</exec_depend>
  <exec_depend>python3-distributed</exec_depend>
  <exec_depend>python3-pyarrow</exec_depend>
  <exec_depend>python3-foxglove-sdk</exec_depend>
  <!-- the WebSocket client of halfev-bench's Foxglove case and of the tests -->
  <exec_depend>python3-websockets</exec_depend>

  <!-- halfev_ros.testing is a pytest plugin: pytest runs with the package -->
  <exec_depend>python3-pytest</exec_depend>
  <test_depend>python3-pytest-timeout</test_depend>
  <test_depend>python3-pytest-xdist</test_depend>
  <!-- test/test_lint.py runs ruff; rosdep installs it with pip -->
  <test_depend>python3-ruff-pip</test_depend>
  <!-- and mypy (settings in mypy.ini) -->
  <test_depend>python3-mypy</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
