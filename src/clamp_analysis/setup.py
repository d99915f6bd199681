"""ament_python package clamp_analysis: installs with colcon (ament index, lib/clamp_analysis/<exe>) and with pip."""
from setuptools import find_packages, setup

package_name = 'clamp_analysis'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    package_data={package_name: ['data/*.yaml']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ],
    install_requires=['setuptools', 'numpy', 'scipy', 'pyyaml', 'matplotlib'],
    zip_safe=True,
    maintainer='clamp emulator team',
    maintainer_email='clamp-emulator@example.com',
    description='Measurement import, residuals, effect library, fitting and validation',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [

        ],
    },
)
