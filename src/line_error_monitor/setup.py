from glob import glob

from setuptools import find_packages, setup

package_name = 'line_error_monitor'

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
    description='Line-tracking error statistics, diagnostics, reports and recordings.',
    license='Apache-2.0',
    extras_require={'test': ['pytest']},
    entry_points={
        'console_scripts': [
            'monitor = line_error_monitor.monitor_node:main',
            'report = line_error_monitor.report:main',
        ],
    },
)
