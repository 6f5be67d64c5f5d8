from setuptools import find_packages, setup

package_name = 'foosball_core'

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
    description='The leaf of the workspace: table model, shared types, messages, topics, '
                'node runner, config loader, calibration.',
    license='Apache-2.0',
)
