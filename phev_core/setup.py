from setuptools import find_packages, setup

package_name = 'phev_core'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', ['config/vehicle_table1.yaml', 'config/gothenburg_commute.yaml']),
    ],
    package_data={package_name: ['maps/*.csv', 'maps/README.md', 'maps/licenses/*']},
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='PHEV energy-management maintainers',
    maintainer_email='maintainers@phev-energy.org',
    description='Trips, trip bags, scenarios and bag type support of the PHEV stack.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'import_trip = phev_core.commands:import_trip',
            'trip_summary = phev_core.commands:trip_summary',
            'model_fit = phev_core.commands:model_fit',
            'synth_trips = phev_core.commands:synth_trips',
        ],
    },
)
