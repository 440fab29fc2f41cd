"""The transfer-alignment graph: master bridge, slave IMU bridge and the alignment node, all
configured by one params file.

    ros2 launch transfer_alignment transfer_alignment.launch.py \
        [params_file:=my.yaml] [namespace:=/left_wing] [use_sim_time:=true]
"""
import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

NODES = ("master_bridge", "slave_imu", "alignment")


def generate_launch_description():
    config = os.path.join(get_package_share_directory("transfer_alignment"), "config",
                          "alignment.yaml")
    params = [LaunchConfiguration("params_file"),
              {"use_sim_time": LaunchConfiguration("use_sim_time")}]
    return LaunchDescription([
        DeclareLaunchArgument("params_file", default_value=config,
                              description="ROS 2 params file of all three nodes"),
        DeclareLaunchArgument("namespace", default_value="",
                              description="namespace of the whole graph, e.g. /left_wing"),
        DeclareLaunchArgument("use_sim_time", default_value="false",
                              description="follow /clock (replayed recordings)"),
        *(Node(package="transfer_alignment", executable=name, name=name,
               namespace=LaunchConfiguration("namespace"), parameters=params, output="screen")
          for name in NODES),
    ])
