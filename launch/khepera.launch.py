"""
Launch the controller (and optionally mocap_range) of a real Khepera IV, in its driver's namespace.

``namespace`` is the driver's robot name (zvafe/khepera4-ros2-stack: its ``robot_name``,
``khepera_1``; Robotic-Park-Lab/uned_kheperaIV_ros_pkg: its ``id``, ``khepera01``): the
controller's ``cmd_vel`` is then the driver's (docs/real_robot.md). ``cmd_vel`` remaps it
instead; the MoCap pose topics default to ``/mocap/<namespace>/pose`` and
``/mocap/target/pose``.
"""
from launch import LaunchContext, LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.substitutions import FindPackageShare

from circumnav_ros.config import read_sections, simulator_parameters


def nodes(context: LaunchContext) -> list[Node]:
    """Return controller -> the driver's cmd_vel, and mocap_range when ``use_mocap``."""
    def arg(name: str) -> str:
        return LaunchConfiguration(name).perform(context)

    sections = read_sections(arg('params_file'))
    out = [Node(package='circumnav_ros', executable='controller', name='controller',
                namespace=arg('namespace'), output='screen',
                parameters=[sections['controller'],
                            {'autostart': arg('autostart').lower() == 'true'}],
                remappings=[('cmd_vel', arg('cmd_vel'))])]
    if arg('use_mocap').lower() == 'true':
        out.append(Node(package='circumnav_ros', executable='mocap_range', name='mocap_range',
                        namespace=arg('namespace'), output='screen',
                        # its section, and the annulus of its markers from the controller's
                        parameters=[simulator_parameters('mocap_range', sections)],
                        remappings=[('robot_pose', arg('robot_pose')
                                     or f"/mocap/{arg('namespace').strip('/')}/pose"),
                                    ('target_pose', arg('target_pose'))]))
    return out


def generate_launch_description() -> LaunchDescription:
    """Return the launch arguments and the nodes of one Khepera IV (namespaced)."""
    default = PathJoinSubstitution([FindPackageShare('circumnav_ros'), 'config',
                                    'khepera_iv.yaml'])
    return LaunchDescription([
        DeclareLaunchArgument('namespace', default_value='khepera1',
                              description='namespace of this robot: the driver\'s robot name '
                              '(zvafe: robot_name, khepera_1; UNED: id, khepera01)'),
        DeclareLaunchArgument('params_file', default_value=default,
                              description='params file with a controller section'),
        DeclareLaunchArgument('cmd_vel', default_value='cmd_vel',
                              description='the driver\'s velocity topic (plain Twist)'),
        DeclareLaunchArgument('use_mocap', default_value='true',
                              description='compute range from MoCap poses (mocap_range)'),
        DeclareLaunchArgument('robot_pose', default_value='',
                              description='MoCap pose topic of the robot (default: '
                              '/mocap/<namespace>/pose)'),
        DeclareLaunchArgument('target_pose', default_value='/mocap/target/pose',
                              description='MoCap pose topic of the target'),
        DeclareLaunchArgument('autostart', default_value='true',
                              description='the controller configures and activates itself; '
                              'false: it waits unconfigured for a lifecycle manager'),
        OpaqueFunction(function=nodes),
    ])
