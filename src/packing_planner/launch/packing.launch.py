"""Launch sim_node, worker_node, manager_node and executor_node, each restarted 1 s after a crash (full ROS 2
installs; `ros2 launch packing_planner packing.launch.py`). On a PyPI-only install, where `launch` does not exist, use `packing bringup`.

Arguments: config_file (PackingConfig YAML; default: the installed share/packing_planner/config/
packing.yaml), namespace (of the whole suite; every name is relative), placement_policy
(hm | hm-j | stable-hm | packit | random), sequence_policy (bbox | volume | random | bestfit | sp),
call_timeout (s), worker_checkpoint / manager_checkpoint (of a learned placement / sequence policy; empty:
a heuristic, or the shipped one for pp / sp).
"""
import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node
from launch_ros.parameter_descriptions import ParameterValue

INSTALLED_CONFIG = os.path.join(get_package_share_directory("packing_planner"), "config", "packing.yaml")


def generate_launch_description() -> LaunchDescription:
    arguments = [
        DeclareLaunchArgument("config_file", default_value=INSTALLED_CONFIG, description="PackingConfig YAML"),
        DeclareLaunchArgument("namespace", default_value="", description="namespace of the whole suite"),
        DeclareLaunchArgument("placement_policy", default_value="hm", description="worker's default policy"),
        DeclareLaunchArgument("sequence_policy", default_value="bbox", description="select_object's policy"),
        DeclareLaunchArgument("call_timeout", default_value="30.0", description="s, manager's per-call timeout"),
        DeclareLaunchArgument("worker_checkpoint", default_value="", description="learned placement_policy's"),
        DeclareLaunchArgument("manager_checkpoint", default_value="", description="learned sequence_policy's"),
    ]
    config_file = {"config_file": ParameterValue(LaunchConfiguration("config_file"), value_type=str)}
    namespace = LaunchConfiguration("namespace")
    nodes = [
        Node(package="packing_sim", executable="sim_node", name="sim_node", namespace=namespace,
             output="screen", respawn=True, respawn_delay=1.0,
             parameters=[config_file]),
        Node(package="packing_planner", executable="worker_node", name="worker_node", namespace=namespace,
             output="screen", respawn=True, respawn_delay=1.0,
             parameters=[config_file, {
                 "placement_policy": LaunchConfiguration("placement_policy"),
                 "worker_checkpoint": ParameterValue(LaunchConfiguration("worker_checkpoint"), value_type=str),
             }]),
        Node(package="packing_planner", executable="manager_node", name="manager_node", namespace=namespace,
             output="screen", respawn=True, respawn_delay=1.0,
             parameters=[config_file, {
                 "sequence_policy": LaunchConfiguration("sequence_policy"),
                 "call_timeout": ParameterValue(LaunchConfiguration("call_timeout"), value_type=float),
                 "manager_checkpoint": ParameterValue(LaunchConfiguration("manager_checkpoint"), value_type=str),
             }]),
        Node(package="packing_sim", executable="executor_node", name="executor_node", namespace=namespace,
             output="screen", respawn=True, respawn_delay=1.0, parameters=[config_file]),
    ]
    return LaunchDescription(arguments + nodes)
