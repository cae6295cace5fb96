"""Package layout for setuptools (the metadata is in pyproject.toml): the ``neffer`` package
and its subpackages, and the config tree ``conf/`` at the top of the repository shipped as the
package ``neffer.conf``, its YAML files as package data."""

from setuptools import find_packages, setup

setup(
    packages=[*find_packages(include=["neffer", "neffer.*"]), "neffer.conf"],
    package_dir={"neffer.conf": "conf"},
    package_data={"neffer.conf": ["*.yaml", "*/*.yaml", "*/*/*.yaml"]},
)
