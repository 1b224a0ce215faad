from glob import glob

from setuptools import find_packages, setup

package_name = 'rcas_braking'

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
    description="RCAS braking trajectory prediction from the tram's longitudinal dynamics (eq. 4).",
    license='Apache-2.0',
    extras_require={'test': ['pytest']},
    entry_points={
        'console_scripts': [
            'braking_node = rcas_braking.node:main',
            'braking_plot = rcas_braking.plot:main',
        ],
    },
)
