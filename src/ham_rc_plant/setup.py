"""setuptools build for the ament_python package ham_rc_plant (see package.xml)."""

from setuptools import find_packages, setup

package_name = 'ham_rc_plant'

setup(
    name=package_name,
    version='0.1.0',  # keep equal to package.xml (checked by test/test_packaging.py)
    packages=find_packages(exclude=['test', 'test.*']),
    data_files=[
        # ament index marker: lets ament_index / `ros2 run` find the package
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        # URDFs shipped with the plant (models/robots.py finds them here, or in the source
        # tree for an editable install)
        ('share/' + package_name + '/urdf', ['urdf/paper_two_link.urdf']),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='ham_rc developers',
    maintainer_email='dev@ham-rc.invalid',
    description='ham_rc plant: the simulated plant as a ROS 2 node.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'plant = ham_rc_plant.node:main',
        ],
    },
)
