"""Launch sim_node, worker_node and manager_node (full ROS 2 installs; `ros2 launch packing_planner
packing.launch.py`). On a PyPI-only install, where `launch` does not exist, use `packing bringup`.

Arguments: config_file (PackingConfig YAML; empty: built-in defaults), placement_policy
(hm | stable-hm | packit | random), sequence_policy (bbox | volume | random), call_timeout (s),
worker_checkpoint / manager_checkpoint (of a learned placement / sequence policy; empty for heuristics).
"""
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node
from launch_ros.parameter_descriptions import ParameterValue


def generate_launch_description() -> LaunchDescription:
    arguments = [
        DeclareLaunchArgument("config_file", default_value="", description="PackingConfig YAML; empty: defaults"),
        DeclareLaunchArgument("placement_policy", default_value="hm", description="worker's default policy"),
        DeclareLaunchArgument("sequence_policy", default_value="bbox", description="select_object's policy"),
        DeclareLaunchArgument("call_timeout", default_value="30.0", description="s, manager's per-call timeout"),
        DeclareLaunchArgument("worker_checkpoint", default_value="", description="learned placement_policy's"),
        DeclareLaunchArgument("manager_checkpoint", default_value="", description="learned sequence_policy's"),
    ]
    config_file = {"config_file": ParameterValue(LaunchConfiguration("config_file"), value_type=str)}
    nodes = [
        Node(package="packing_sim", executable="sim_node", name="sim_node", output="screen",
             parameters=[config_file]),
        Node(package="packing_planner", executable="worker_node", name="worker_node", output="screen",
             parameters=[config_file, {
                 "placement_policy": LaunchConfiguration("placement_policy"),
                 "worker_checkpoint": ParameterValue(LaunchConfiguration("worker_checkpoint"), value_type=str),
             }]),
        Node(package="packing_planner", executable="manager_node", name="manager_node", output="screen",
             parameters=[config_file, {
                 "sequence_policy": LaunchConfiguration("sequence_policy"),
                 "call_timeout": ParameterValue(LaunchConfiguration("call_timeout"), value_type=float),
                 "manager_checkpoint": ParameterValue(LaunchConfiguration("manager_checkpoint"), value_type=str),
             }]),
    ]
    return LaunchDescription(arguments + nodes)
