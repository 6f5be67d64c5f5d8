from setuptools import find_packages, setup

package_name = 'foosball_vision'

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
    description='camera_node (V4L2 or video file) and tracker_node (ball detection, filtering).',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'camera_node = foosball_vision.camera_node:main',
            'tracker_node = foosball_vision.tracker_node:main',
        ],
    },
)
