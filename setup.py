"""Ships the top-level data folders inside the package when a wheel is built.

``aircraft/`` (JSBSim models, systems, airframe metadata) and ``mission_configs/`` live at the
top of the repository; a regular (non-editable) install copies them into
``cpf_guidance/_data/`` so that ``cpf sitl`` finds its default mission and airframes without a
checkout. :mod:`cpf_guidance.resources` looks there first, then in the checkout.
"""

import shutil
from pathlib import Path

from setuptools import setup
from setuptools.command.build_py import build_py

DATA_DIRS = ("aircraft", "mission_configs", "campaigns")


class BuildPyWithData(build_py):
    def run(self):
        super().run()
        root = Path(__file__).resolve().parent
        target = Path(self.build_lib) / "cpf_guidance" / "_data"
        for name in DATA_DIRS:
            src = root / name
            if src.is_dir():
                shutil.copytree(src, target / name, dirs_exist_ok=True,
                                ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))


setup(cmdclass={"build_py": BuildPyWithData})
