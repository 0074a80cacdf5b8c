"""Build script of the reff_bags ament_python package."""

from setuptools import find_packages, setup

PACKAGE = 'reff_bags'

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
    description='Record, replay, recover and evaluate rosbag2 MCAP bags of the reff stack.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'recorder_node = reff_bags.recorder_node:main',
            'player_node = reff_bags.player_node:main',
            'reff_record = reff_bags.recorder_node:record_main',
            'reff_play = reff_bags.player_node:play_main',
            'reff_bag_info = reff_bags.bag_info:main',
            'reff_bag_recover = reff_bags.bag_recovery:main',
            'reff_bag_evaluate = reff_bags.bag_evaluation:main',
            'reff_scan_trace = reff_bags.scan_trace:main',
        ],
    },
)
