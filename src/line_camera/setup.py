from glob import glob

from setuptools import find_packages, setup

package_name = 'line_camera'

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
    description='Line perception: the line x-error, the DQN state and the VNS baseline.',
    license='Apache-2.0',
    extras_require={'test': ['pytest']},
    entry_points={
        'console_scripts': [
            'line_camera = line_camera.line_camera_node:main',
            'vns_follower = line_camera.vns_follower_node:main',
        ],
        # Controllers of the evaluation harness (docs/ARCHITECTURE.md, line_error_monitor).
        'line_error_monitor.controllers': [
            'vns = line_camera.vns:vns',
            'vns_continuous = line_camera.vns:vns_continuous',
        ],
    },
)
