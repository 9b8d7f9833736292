from glob import glob

from setuptools import find_packages, setup

package_name = 'fwmr_sim'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob('config/*.yaml')),
        ('share/' + package_name + '/tracks', glob('tracks/*')),
        ('share/' + package_name + '/urdf', glob('urdf/*.urdf')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='Line Follow DQN maintainers',
    maintainer_email='maintainers@line-follow-dqn.org',
    description='PyBullet four-wheel skid-steer robot with an RGB camera on line tracks.',
    license='Apache-2.0',
    extras_require={'test': ['pytest']},
    entry_points={
        'console_scripts': [
            'fwmr_sim = fwmr_sim.sim_node:main',
        ],
    },
)
