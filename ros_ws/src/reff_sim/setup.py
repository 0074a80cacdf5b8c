"""Build script of the reff_sim ament_python package."""

from setuptools import find_packages, setup

PACKAGE = 'reff_sim'

setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    package_data={PACKAGE: ['py.typed']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE]),
        ('share/' + PACKAGE, ['package.xml']),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='reff developers',
    maintainer_email='dev@reff.invalid',
    description=(
        'PyBullet simulator of the Point-robot navigation tasks, with per-category LiDAR'
        ' and IMU.'),
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'sim_node = reff_sim.sim_node:main',
        ],
    },
)
