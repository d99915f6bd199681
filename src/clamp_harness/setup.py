"""ament_python package clamp_harness: installs with colcon (ament index, lib/clamp_harness/<exe>) and with pip."""
from setuptools import find_packages, setup

package_name = 'clamp_harness'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    package_data={package_name: ['data/*.yaml', 'data/*.xml', 'data/*.json']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ],
    install_requires=['setuptools', 'numpy', 'scipy', 'pyyaml', 'rosbags', 'matplotlib'],
    zip_safe=True,
    maintainer='clamp emulator team',
    maintainer_email='clamp-emulator@example.com',
    description='In-process loop, ROS 2 launcher, bags, playback, tuning and the clamp CLI',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'clamp = clamp_harness.cli:main',
            'clock = clamp_harness.clock:main',
            'container = clamp_harness.container:main',
        ],
    },
)
