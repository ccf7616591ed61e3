from setuptools import find_packages, setup

package_name = 'formation_sim'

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
    description=('Simulator node: flies the plant (nonlinear 6-DOF dynamics) of every vehicle; '
                 'publishes /clock and odometry.'),
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'sim = formation_sim.sim_node:main',
        ],
    },
)
