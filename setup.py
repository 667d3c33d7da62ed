"""Builds the Python module bboxpred (python/) from the headers with pybind11.

Into a virtual environment, with Debian's python3-pybind11 and no download:
    /usr/bin/python3 -m venv --system-site-packages .venv
    .venv/bin/pip install --no-build-isolation .
CMake builds the same module with -DBBOXPRED_BUILD_PYTHON=ON. Compiled without -march:
the library chooses its LSTM kernels at run time.
"""
from __future__ import annotations

import os
import re
import shlex
import subprocess

from pybind11.setup_helpers import Pybind11Extension, build_ext
from setuptools import setup

ROOT = os.path.dirname(os.path.abspath(__file__))


def version() -> str:
    with open(os.path.join(ROOT, "CMakeLists.txt")) as f:
        match = re.search(r"project\(bboxpred VERSION ([0-9.]+)", f.read())
    assert match, "no project version in CMakeLists.txt"
    return match.group(1)


def module_sources() -> list[str]:
    """The extension's sources as python/CMakeLists.txt lists them: one list for both builds."""
    with open(os.path.join(ROOT, "python", "CMakeLists.txt")) as f:
        match = re.search(r"pybind11_add_module\(bboxpred_python MODULE([^)]*)\)", f.read())
    assert match, "no pybind11_add_module(bboxpred_python ...) in python/CMakeLists.txt"
    return [t.replace("${PROJECT_SOURCE_DIR}/", "") if t.startswith("${") else f"python/{t}" for t in match.group(1).split()]


def eigen_include() -> list[str]:
    """Eigen's include directory, from pkg-config when it is there."""
    try:
        flags = subprocess.run(["pkg-config", "--cflags-only-I", "eigen3"], capture_output=True, text=True,
                               check=True).stdout
    except (OSError, subprocess.CalledProcessError):
        flags = ""
    return [f[2:] for f in shlex.split(flags) if f.startswith("-I")] or ["/usr/include/eigen3"]


os.makedirs(os.path.join(ROOT, "build-pip"), exist_ok=True)

extension = Pybind11Extension(
    "bboxpred._core",
    module_sources(),
    include_dirs=["include", "cli", *eigen_include()],
    define_macros=[("BBOXPRED_VERSION", f'"{version()}"')],
    extra_compile_args=["-O3", "-g0", "-pthread"],
    extra_link_args=["-pthread"],
    cxx_std=17,
)

setup(
    name="bboxpred",
    version=version(),
    description="PV-LSTM pedestrian 3D bounding box prediction and its metrics (ADE, FDE, AIOU, FIOU)",
    license="MIT",
    python_requires=">=3.9",
    install_requires=["numpy"],
    package_dir={"": "python"},
    packages=["bboxpred"],
    package_data={"bboxpred": ["__init__.pyi", "py.typed"]},
    ext_modules=[extension],
    cmdclass={"build_ext": build_ext},
    zip_safe=False,
    # Intermediate files out of the source tree (build/ is CMake's).
    options={"build": {"build_base": "build-pip"}, "egg_info": {"egg_base": "build-pip"}},
)
