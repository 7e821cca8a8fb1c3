from setuptools import find_packages, setup

package_name = 'phev_fleet'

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
    maintainer='PHEV energy-management maintainers',
    maintainer_email='maintainers@phev-energy.org',
    description='Fleet scale on Ray: synthetic commuters, plans for every commuter, strategy evaluation and report.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'fleet_synth = phev_fleet.commands:fleet_synth',
            'fleet_plan = phev_fleet.commands:fleet_plan',
            'fleet_eval = phev_fleet.commands:fleet_eval',
            'fleet_report = phev_fleet.commands:fleet_report',
        ],
    },
)
