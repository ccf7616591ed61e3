from setuptools import find_packages, setup

package_name = 'formation_agent'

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
    maintainer='formation developers',
    maintainer_email='dev@formation-robotics.org',
    description=('Agent node: one per quadrotor, computes its consensus formation control from its '
                 "own odometry and its in-neighbours' consensus topics."),
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'agent = formation_agent.agent_node:main',
            'agents = formation_agent.agent_group:main',
        ],
    },
)
