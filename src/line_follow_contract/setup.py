from setuptools import find_packages, setup

package_name = 'line_follow_contract'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    package_data={package_name: ['fastdds_loopback.xml']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='Line Follow DQN maintainers',
    maintainer_email='maintainers@line-follow-dqn.org',
    description='The contract between the line-following nodes: runtime, parameters, codecs, '
                'lockstep control and process launching.',
    license='Apache-2.0',
    extras_require={'test': ['pytest']},
)
