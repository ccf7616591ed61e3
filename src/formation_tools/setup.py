from setuptools import find_packages, setup

package_name = 'formation_tools'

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
    description=('The formation command (check, simulate, fly, analyze, graph, ...) and a ros2 CLI '
                 'subset.'),
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'live = formation_tools.live_node:main',
        ],
    },
)
