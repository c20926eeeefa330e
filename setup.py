from glob import glob

from setuptools import find_packages, setup

package_name = 'circumnav_ros'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    package_data={package_name: ['py.typed']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob('config/*.yaml')),
        ('share/' + package_name + '/launch', glob('launch/*.launch.py')),
    ],
    install_requires=['setuptools', 'numpy', 'pyyaml', 'matplotlib', 'rosbags>=0.11.9,<0.12'],
    zip_safe=True,
    maintainer='circumnav_ros developers',
    maintainer_email='circumnav@example.com',
    description='Range-only safe target circumnavigation for differential-drive robots',
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
            'circumnav = circumnav_ros.cli:main',
            'controller = circumnav_ros.nodes.controller:main',
            'sim_robot = circumnav_ros.nodes.sim_robot:main',
            'mocap_range = circumnav_ros.nodes.mocap_range:main',
            'fleet_sim = circumnav_ros.nodes.fleet_sim:main',
        ],
    },
)
