from setuptools import find_packages, setup

package_name = 'foosball_agents'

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
    description='Game-AI agents SB, IB, RS, EA, RHEA, DQN; forward model, registry, agent_node.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'agent_node = foosball_agents.agent_node:main',
        ],
    },
)
