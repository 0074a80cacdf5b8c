"""Build script of the reff_reward ament_python package."""

from setuptools import find_packages, setup

PACKAGE = 'reff_reward'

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
        'Effective-resistance intrinsic reward: LiDAR graph, R_eff, r_int and kappa,'
        ' free of ROS.'),
    license='Apache-2.0',
)
