"""Build script of the reff_policy ament_python package."""

from setuptools import find_packages, setup

PACKAGE = 'reff_policy'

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
        'PPO with the effective-resistance reward: training, evaluation and a policy node.'),
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'policy_node = reff_policy.policy_node:main',
            'reff_train = reff_policy.train:main',
            'reff_evaluate = reff_policy.evaluate:main',
            'reff_benchmark = reff_policy.benchmark:main',
            'reff_tune = reff_policy.tuning:main',
            'reff_appendix = reff_policy.appendix:main',
        ],
    },
)
