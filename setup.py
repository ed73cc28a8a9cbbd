"""Package discovery for mvbench; everything else is in pyproject.toml.

envs/ and encoders/ sit at the top of the repository (the design card's layout) but install as
``mvbench.envs`` and ``mvbench.encoders`` (``package-dir`` in pyproject.toml). pyproject.toml's
``packages.find`` cannot discover packages under a remapped directory, so the package list is computed
here: every package under mvbench/, envs/ and encoders/, found automatically, so that a new subpackage
can never be left out of the wheel (tests/test_packaging.py builds one and checks).
"""

from setuptools import find_packages, setup

MAPPED = {"mvbench": "mvbench", "mvbench.envs": "envs", "mvbench.encoders": "encoders"}


def packages() -> list[str]:
    found = []
    for name, folder in MAPPED.items():
        found.append(name)
        found += [f"{name}.{sub}" for sub in find_packages(folder) if f"{name}.{sub}" not in MAPPED]
    return sorted(set(found))


setup(packages=packages())
