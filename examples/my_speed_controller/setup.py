# Copyright 2026 halfev_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Packaging of the example speed controller as an ament_python package (colcon or pip)."""

from setuptools import find_packages, setup

PACKAGE_NAME = 'my_speed_controller'

setup(
    name=PACKAGE_NAME,
    version='0.1.0',
    packages=find_packages(include=[PACKAGE_NAME, PACKAGE_NAME + '.*']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE_NAME]),
        ('share/' + PACKAGE_NAME, ['package.xml']),
    ],
    install_requires=['setuptools'],
    zip_safe=False,
    maintainer='halfev_ros maintainers',
    maintainer_email='halfev_ros@example.invalid',
    description='Example speed controller node tested against the halfev_ros plant.',
    license='Apache-2.0',
    extras_require={'test': ['pytest']},
    entry_points={'console_scripts': [
        f'speed_controller = {PACKAGE_NAME}.speed_controller:main',
    ]},
)
