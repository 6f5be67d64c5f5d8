from setuptools import find_packages, setup

package_name = 'foosball_bringup'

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
    maintainer='Foosball maintainers',
    maintainer_email='maintainers@foosball.invalid',
    description='The foosball command line and the launcher for the YAML launch files.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'foosball = foosball_bringup.cli:main',
            'recorder_node = foosball_bringup.recorder_node:main',
        ],
    },
)
