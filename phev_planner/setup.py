from setuptools import find_packages, setup

package_name = 'phev_planner'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', ['config/planner.yaml']),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='PHEV energy-management maintainers',
    maintainer_email='maintainers@phev-energy.org',
    description='Server-side precomputation of discharge strategies: route model from logged trips (Sec. 4), convex '
                'SoC reference (Sec. 3.1), DP cost-to-go (Sec. 3.2), planner node.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'route_fit = phev_planner.commands:route_fit',
            'plan = phev_planner.commands:plan',
            'planner_node = phev_planner.commands:planner_node',
        ],
    },
)
