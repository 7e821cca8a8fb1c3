from setuptools import find_packages, setup

package_name = 'phev_comparison'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', ['config/commute.yaml', 'config/calibration.yaml']),
        ('share/' + package_name + '/cycles',
         ['cycles/udds.csv', 'cycles/hwfet.csv', 'cycles/us06.csv', 'cycles/wltc_class3b.csv',
          'cycles/README.md']),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='PHEV energy-management maintainers',
    maintainer_email='maintainers@phev-energy.org',
    description='The strategy comparison: strategy table, ROS and library engines composing planner, ECMS and '
                'plant, yardsticks, calibration, recorder and report.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'commute = phev_comparison.commands:commute',
            'report = phev_comparison.commands:report',
            'recorder = phev_comparison.commands:recorder',
            'cycle = phev_comparison.commands:cycle',
            'calibrate = phev_comparison.commands:calibrate',
        ],
    },
)
