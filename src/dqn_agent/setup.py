from glob import glob

from setuptools import find_packages, setup

package_name = 'dqn_agent'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob('config/*.yaml')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='Line Follow DQN maintainers',
    maintainer_email='maintainers@line-follow-dqn.org',
    description='The paper CNN deep Q-network for line following, trained through ROS 2.',
    license='Apache-2.0',
    extras_require={'test': ['pytest']},
    entry_points={
        'console_scripts': [
            'drive = dqn_agent.drive_node:main',
            'train = dqn_agent.train_cli:main',
        ],
        'line_error_monitor.controllers': [
            'dqn = dqn_agent.policy:make_controller',
        ],
    },
)
