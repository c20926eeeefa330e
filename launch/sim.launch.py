"""Launch sim_robot and controller in a namespace (real Jazzy install; simulated time)."""
from launch import LaunchContext, LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.substitutions import FindPackageShare

from circumnav_ros.config import read_sections, simulator_parameters


def nodes(context: LaunchContext) -> list[Node]:
    """
    Return the two nodes with their sections of the params file (namespace-proof).

    sim_robot also takes the robot's hardware from the controller section (declared once).
    """
    sections = read_sections(LaunchConfiguration('params_file').perform(context))
    namespace = LaunchConfiguration('namespace').perform(context)
    lockstep = LaunchConfiguration('lockstep').perform(context).lower() == 'true'
    autostart = LaunchConfiguration('autostart').perform(context).lower() == 'true'
    return [
        Node(package='circumnav_ros', executable='sim_robot', name='sim_robot',
             namespace=namespace, output='screen',
             parameters=[simulator_parameters('sim_robot', sections),
                         {'publish_clock': True, 'lockstep': lockstep}]),
        Node(package='circumnav_ros', executable='controller', name='controller',
             namespace=namespace, output='screen',
             parameters=[sections['controller'], {'use_sim_time': True,
                                                  'autostart': autostart}]),
    ]


def generate_launch_description() -> LaunchDescription:
    """Return sim_robot (owning /clock, lockstep) and controller, both in ``namespace``."""
    default = PathJoinSubstitution([FindPackageShare('circumnav_ros'), 'config',
                                    'paper_sim.yaml'])
    return LaunchDescription([
        DeclareLaunchArgument('namespace', default_value='robot1',
                              description='namespace of this robot (several compose)'),
        DeclareLaunchArgument('params_file', default_value=default,
                              description='params file with controller and sim_robot'),
        DeclareLaunchArgument('lockstep', default_value='true',
                              description='sim steps after each command (fast, load-free)'),
        DeclareLaunchArgument('autostart', default_value='true',
                              description='the controller configures and activates itself; '
                              'false: it waits unconfigured for a lifecycle manager'),
        OpaqueFunction(function=nodes),
    ])
