from setuptools import find_packages, setup

package_name = 'phev_bringup'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', ['config/commute.yaml', 'config/calibration.yaml']),
        ('share/' + package_name + '/launch', ['launch/commute.launch.py']),
        ('share/' + package_name + '/foxglove', ['foxglove/run_bag_layout.json']),
        ('share/' + package_name + '/cycles',
         ['cycles/udds.csv', 'cycles/hwfet.csv', 'cycles/us06.csv', 'cycles/wltc_class3b.csv',
                                              'cycles/README.md']),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='PHEV energy-management maintainers',
    maintainer_email='maintainers@phev-energy.org',
    description='Parameter files, launch file, the comparison engines composing planner, ECMS and plant nodes, '
                'recorder and report.',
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
