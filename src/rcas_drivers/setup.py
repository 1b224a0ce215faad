from glob import glob

from setuptools import find_packages, setup

package_name = 'rcas_drivers'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob('config/*.dbc')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='RCAS developers',
    maintainer_email='rcas-dev@example.org',
    description='RCAS sensor drivers: GNSS from NMEA 0183, the tachograph speed from CAN with a DBC.',
    license='Apache-2.0',
    extras_require={'test': ['pytest']},
    entry_points={
        'console_scripts': [
            'gnss_driver_node = rcas_drivers.gnss_node:main',
            'tacho_driver_node = rcas_drivers.tacho_node:main',
        ],
    },
)
