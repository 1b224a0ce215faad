from glob import glob

from setuptools import find_packages, setup

package_name = 'rcas_collision'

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
    maintainer='RCAS developers',
    maintainer_email='rcas-dev@example.org',
    description="RCAS collision decision: warns the driver when the braking trajectory would not stop short of the other tram.",
    license='Apache-2.0',
    extras_require={'test': ['pytest']},
    entry_points={
        'console_scripts': [
            'collision_node = rcas_collision.node:main',
            'driver_alert_node = rcas_collision.alert_node:main',
        ],
    },
)
