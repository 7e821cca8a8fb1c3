from setuptools import find_packages, setup

package_name = 'phev_bringup'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/launch', ['launch/commute.launch.py']),
        ('share/' + package_name + '/foxglove', ['foxglove/run_bag_layout.json']),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='PHEV energy-management maintainers',
    maintainer_email='maintainers@phev-energy.org',
    description='Launch file, Foxglove layout, and the comparison commands of phev_comparison under this '
                "package's name.",
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'commute = phev_bringup.commands:commute',
            'report = phev_bringup.commands:report',
            'recorder = phev_bringup.commands:recorder',
            'cycle = phev_bringup.commands:cycle',
            'calibrate = phev_bringup.commands:calibrate',
        ],
    },
)
