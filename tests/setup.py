"""The test suite as a test-only ament_python package: `colcon test` runs pytest here (the
tests stay in tests/, the workspace's top level), `colcon test-result` reports them."""

from setuptools import setup

package_name = 'phev_tests'

setup(
    name=package_name,
    version='0.1.0',
    packages=[],
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ],
    install_requires=['setuptools'],
    tests_require=['pytest'],
    zip_safe=True,
    maintainer='PHEV energy-management maintainers',
    maintainer_email='maintainers@phev-energy.org',
    description="The workspace's test suite (end to end across the packages and their executables).",
    license='Apache-2.0',
)
