"""ament_python package clamp_plant: installs with colcon (ament index, lib/clamp_plant/<exe>) and with pip."""
from setuptools import find_packages, setup

package_name = 'clamp_plant'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    package_data={package_name: ['data/*.yaml']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('lib/clamp_plant', ['launchers/plant']),
    ],
    install_requires=['setuptools', 'numpy', 'scipy', 'pyyaml'],
    zip_safe=True,
    maintainer='clamp emulator team',
    maintainer_email='clamp-emulator@example.com',
    description='Knee-lever clamp plant: kinematics, dynamics, clamping, actuators, effects, reduced model',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'plant = clamp_plant.node:main'
        ],
    },
)
