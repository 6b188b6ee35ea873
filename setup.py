"""Build hook: ship the top-level conf/ inside the package (as shiftnorm/_conf) in wheels and
non-editable installs, so shiftnorm-train finds its Hydra configs without a source tree. Everything
else about the build is in pyproject.toml."""

import shutil
from pathlib import Path

from setuptools import setup
from setuptools.command.build_py import build_py

ROOT = Path(__file__).resolve().parent


class BuildPyWithConf(build_py):
    def run(self) -> None:
        super().run()
        if not self.editable_mode:  # an editable install reads <repo>/conf directly
            shutil.copytree(ROOT / "conf", Path(self.build_lib) / "shiftnorm" / "_conf", dirs_exist_ok=True)


setup(cmdclass={"build_py": BuildPyWithConf})
