from setuptools import find_packages, setup

package_name = 'phev_ecms'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', ['config/ecms.yaml']),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='PHEV energy-management maintainers',
    maintainer_email='maintainers@phev-energy.org',
    description='On-line ECMS controller at 100 Hz (Sec. 5.1, Eq. 19) with the SoC-reference, cost-to-go and CDCS '
                'equivalence-factor laws (Eqs. 20-23).',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'ecms_node = phev_ecms.commands:ecms_node',
        ],
    },
)
