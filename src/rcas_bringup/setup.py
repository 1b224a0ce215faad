from glob import glob

from setuptools import find_packages, setup

package_name = 'rcas_bringup'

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
    description="RCAS entry script, bag replay, field-test scenario generator and the field-test job.",
    license='Apache-2.0',
    extras_require={'test': ['pytest']},
    entry_points={
        'console_scripts': [
            'rcas_tram = rcas_bringup.tram:main',
            'rcas_replay = rcas_bringup.replay:main',
            'rcas_scenario = rcas_bringup.scenario:main',
            'rcas_fieldtests = rcas_bringup.fieldtests:main',
            'recorder_node = rcas_bringup.recorder:main',
        ],
    },
)
