"""Build script of the reff_bringup ament_python package."""

from glob import glob

from setuptools import find_packages, setup

PACKAGE = 'reff_bringup'

setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    package_data={PACKAGE: ['py.typed']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE]),
        ('share/' + PACKAGE, ['package.xml']),
        ('share/' + PACKAGE + '/launch', sorted(glob('launch/*.launch.py'))),
        ('share/' + PACKAGE + '/params', sorted(glob('params/*.yaml'))),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='reff developers',
    maintainer_email='dev@reff.invalid',
    description='Bring-up of the reff stack: reff_stack, reff_demo, a launch file and '
                'parameter files.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'reff_stack = reff_bringup.stack:main',
            'reff_demo = reff_bringup.demo:main',
        ],
    },
)
