"""
Launch a fleet's controllers for real Kheperas: robot0 .. robot{N-1}, ring remappings.

With ``all_pairs`` each controller gets ``peers`` (every robot's name) and hears each other
robot's target range on ``peers/<name>/target_range``, remapped from that robot's ``range``;
the inter-robot ranges ``peers/<name>/range`` are the UWB driver's, in its namespace.
"""
from launch import LaunchContext, LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.substitutions import FindPackageShare

from circumnav_ros.config import read_sections
from circumnav_ros.core.ring import namespace, neighbours
from circumnav_ros.sim.fleet import Fleet


def nodes(context: LaunchContext) -> list[Node]:
    """Return one controller per robot, its neighbours' (or peers') target ranges remapped."""
    def arg(name: str) -> str:
        return LaunchConfiguration(name).perform(context)

    sections = read_sections(arg('params_file'))
    robots = Fleet(robots=int(arg('robots'))).robots  # the fleet's own bounds (2 .. 12)
    sim_time = {'use_sim_time': arg('use_sim_time').lower() == 'true'}
    autostart = {'autostart': arg('autostart').lower() == 'true'}
    all_pairs = arg('all_pairs').lower() == 'true'
    names = [namespace(i) for i in range(robots)]
    out = []
    for i in range(robots):
        ahead, behind = neighbours(i, robots)
        parameters = [sections['controller'], sim_time, autostart]
        if all_pairs:
            parameters.append({'peers': names})
            remaps = [(f'peers/{name}/target_range', f'/{name}/range') for name in names
                      if name != names[i]]
        else:
            remaps = [('neighbor_ahead/range', f'/{namespace(ahead)}/range'),
                      ('neighbor_behind/range', f'/{namespace(behind)}/range')]
        out.append(Node(package='circumnav_ros', executable='controller', name='controller',
                        namespace=namespace(i), output='screen', parameters=parameters,
                        remappings=[*remaps, ('cmd_vel', arg('cmd_vel'))]))
    return out


def generate_launch_description() -> LaunchDescription:
    """Return the launch arguments and the fleet's controllers (robot{i} namespaces)."""
    default = PathJoinSubstitution([FindPackageShare('circumnav_ros'), 'config',
                                    'fleet_3.yaml'])
    return LaunchDescription([
        DeclareLaunchArgument('robots', default_value='3',
                              description='robots on the circle, ids counter-clockwise at the '
                              'start (namespaces robot0 .. robot{N-1})'),
        DeclareLaunchArgument('params_file', default_value=default,
                              description='params file with a controller section'),
        DeclareLaunchArgument('cmd_vel', default_value='cmd_vel',
                              description='each driver\'s velocity topic, relative to its '
                              'namespace (plain Twist)'),
        DeclareLaunchArgument('use_sim_time', default_value='false',
                              description='true: simulated time (fleet_sim\'s /clock), no robots'),
        DeclareLaunchArgument('all_pairs', default_value='false',
                              description='true: all-pairs UWB, every controller hears every '
                              'robot (peers); false: ring neighbours only'),
        DeclareLaunchArgument('autostart', default_value='true',
                              description='the controller configures and activates itself; '
                              'false: it waits unconfigured for a lifecycle manager'),
        OpaqueFunction(function=nodes),
    ])
