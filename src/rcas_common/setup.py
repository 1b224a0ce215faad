from glob import glob

from setuptools import find_packages, setup

package_name = 'rcas_common'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/maps', glob('maps/*.geojson')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='RCAS developers',
    maintainer_email='rcas-dev@example.org',
    description="Track map shared by the RCAS nodes.",
    license='Apache-2.0',
    extras_require={'test': ['pytest']},
)
