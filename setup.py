from glob import glob

from setuptools import find_packages, setup

package_name = "l2b_nav"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test", "test.*"]),
    package_data={package_name: ["models/*.pt", "models/*.json"]},
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/config", glob("config/*.yaml")),
    ],
    python_requires=">=3.10",
    install_requires=["setuptools", "numpy", "pyyaml", "gymnasium>=1.0", "pyrvo>=0.4", "matplotlib",
                      "torch>=2.0"],
    zip_safe=True,
    maintainer="l2b_nav maintainers",
    maintainer_email="l2b_nav@example.com",
    description="L2B crowd-aware navigation with path-clearing beeps: simulator, learning, ROS 2 nodes",
    license="MIT",
    tests_require=["pytest"],
    entry_points={
        "console_scripts": [
            "crowd_sim = l2b_nav.ros.crowd_sim_node:main",
            "policy = l2b_nav.ros.policy_node:main",
        ],
    },
)
