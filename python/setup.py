"""Builds gmmx's C++ extension with CMake for `pip install --no-build-isolation ./python`.

GMMX_SOURCE_DIR: the gmmx source tree (default: the parent of this directory). GMMX_BUILD_DIR: an existing configured build tree to build the module in (e.g. build/release);
otherwise ../build/python is configured (Release, no tests or benchmarks). GMMX_CMAKE_ARGS: extra
arguments for that configure step (e.g. -DGMMX_NATIVE=OFF for a portable module).
"""

import os
import re
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

from setuptools import Extension, setup
from setuptools.command.build_ext import build_ext

# The gmmx source tree: python/.. (GMMX_SOURCE_DIR when this directory was copied elsewhere).
ROOT = Path(os.environ.get("GMMX_SOURCE_DIR") or Path(__file__).resolve().parent.parent)


def project_version() -> str:
    text = (ROOT / "CMakeLists.txt").read_text()
    return re.search(r"project\(gmmx VERSION ([0-9.]+)", text).group(1)


class CMakeBuild(build_ext):
    def build_extension(self, ext):
        build_dir = Path(os.environ.get("GMMX_BUILD_DIR") or ROOT / "build" / "python").resolve()
        if not (build_dir / "CMakeCache.txt").exists():
            subprocess.check_call(
                ["cmake", "-S", str(ROOT), "-B", str(build_dir), "-G", "Ninja", "-DCMAKE_BUILD_TYPE=Release",
                 "-DGMMX_BUILD_TESTS=OFF", "-DGMMX_BUILD_BENCH=OFF", f"-DGMMX_PYTHON={sys.executable}"]
                + shlex.split(os.environ.get("GMMX_CMAKE_ARGS", "")))
        subprocess.check_call(["cmake", "--build", str(build_dir), "--target", "_gmmx"])
        built = sorted((build_dir / "python" / "gmmx").glob("_gmmx*.so"))
        if not built:
            raise RuntimeError(f"no _gmmx module in {build_dir}/python/gmmx (was pybind11 found?)")
        target = Path(self.get_ext_fullpath(ext.name))
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(built[-1], target)


setup(version=project_version(), ext_modules=[Extension("gmmx._gmmx", sources=[])], cmdclass={"build_ext": CMakeBuild})
