from setuptools import find_packages, setup

package_name = 'rcas_sim'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='RCAS developers',
    maintainer_email='rcas-dev@example.org',
    description='RCAS city-scale simulation: the lines of a real network, its traffic, and the '
                'Monte Carlo reliability assessment.',
    license='Apache-2.0',
    extras_require={'test': ['pytest']},
)
