from setuptools import find_packages, setup

package_name = 'phev_plant_sim'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', ['config/plant.yaml']),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='PHEV energy-management maintainers',
    maintainer_email='maintainers@phev-energy.org',
    description='Forward-looking plant simulator: driver, powertrain, battery and trip replay; plant node in lockstep '
                'and realtime modes.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'plant_node = phev_plant_sim.commands:plant_node',
        ],
    },
)
