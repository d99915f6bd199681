"""ament_python package clamp_io: installs with colcon (ament index, lib/clamp_io/<exe>) and with pip."""
from setuptools import find_packages, setup

package_name = 'clamp_io'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    package_data={package_name: ['data/*.yaml']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('lib/clamp_io', ['launchers/io_rack']),
    ],
    install_requires=['setuptools', 'numpy', 'scipy', 'pyyaml'],
    zip_safe=True,
    maintainer='clamp emulator team',
    maintainer_email='clamp-emulator@example.com',
    description='I/O rack: 12-bit ADC/DAC, 1 kHz telegrams with the 1 ms delay scheme, the topic table of the project',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'io_rack = clamp_io.node:main'
        ],
    },
)
