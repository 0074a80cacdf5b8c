"""Build script of the reff_ros ament_python package."""

from setuptools import find_packages, setup

PACKAGE = 'reff_ros'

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
    description='ROS glue shared by the reff nodes.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
        ],
    },
)
