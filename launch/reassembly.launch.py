"""Starts the reassembly node: a mechanism model (YAML, SDFormat or URDF) and a parameters file.

This folder is where `ros2 launch reassembly reassembly.launch.py` finds it once colcon has
installed the package (Cargo.toml's [package.metadata.ros] install_to_share). Arguments:

- model: the mechanism file (default: the package's Bennett linkage, config/bennett.yaml);
- params_file: the node's parameters (default: config/reassembly.params.yaml, every parameter
  at its default);
- namespace: the node's namespace (default: none);
- robot_state_publisher: also start robot_state_publisher on the node's joint_states, for a
  URDF model (it reads the URDF as its robot_description parameter); the node's /tf is then
  turned off (publish_tf false) so that no frame has two parents.

    ros2 launch reassembly reassembly.launch.py model:=/path/robot.urdf robot_state_publisher:=true
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition
from launch.substitutions import Command, LaunchConfiguration, NotSubstitution, PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.substitutions import FindPackageShare


def generate_launch_description():
    share = FindPackageShare("reassembly")
    model = LaunchConfiguration("model")
    with_rsp = LaunchConfiguration("robot_state_publisher")
    return LaunchDescription([
        DeclareLaunchArgument("model", default_value=PathJoinSubstitution([share, "config", "bennett.yaml"]),
                              description="mechanism file: YAML, SDFormat (.sdf) or URDF (.urdf)"),
        DeclareLaunchArgument("params_file", default_value=PathJoinSubstitution([share, "config", "reassembly.params.yaml"]),
                              description="the node's parameters"),
        DeclareLaunchArgument("namespace", default_value="", description="the node's namespace"),
        DeclareLaunchArgument("robot_state_publisher", default_value="false",
                              description="also start robot_state_publisher on joint_states (URDF models)"),
        Node(
            package="reassembly",
            executable="reassembly",
            name="reassembly",
            namespace=LaunchConfiguration("namespace"),
            arguments=["node", "--config", model],
            parameters=[LaunchConfiguration("params_file"), {"publish_tf": NotSubstitution(with_rsp)}],
            output="screen",
        ),
        Node(
            package="robot_state_publisher",
            executable="robot_state_publisher",
            namespace=LaunchConfiguration("namespace"),
            parameters=[{"robot_description": Command(["cat ", model])}],
            condition=IfCondition(with_rsp),
            output="screen",
        ),
    ])
