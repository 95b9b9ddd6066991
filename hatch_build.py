"""Build hook: compiles ``biped5/_kernel.cpp`` (the compiled prediction kernel, ``biped5.kernel``)
into the wheel, against the Pinocchio headers of the ``pin`` wheel, the Eigen headers of
``cmeel-eigen`` and pybind11 (all three build requirements in pyproject.toml). Header-only
Pinocchio: nothing is linked but Python itself. Needs a C++17 compiler (``$CXX``, else
``c++``); takes a few minutes (Pinocchio's templates).
"""

from __future__ import annotations

import os
import shlex
import subprocess
import sys
import sysconfig
import tempfile
from pathlib import Path

from hatchling.builders.hooks.plugin.interface import BuildHookInterface

SOURCE = Path("biped5") / "_kernel.cpp"
# the four BOOST_ ones as Pinocchio's CMake package sets them for its users; no Eigen SIMD:
# its loops peel on the data's address, and results that depend on where malloc put an
# array are what C19 removed from ProxSuite (2 doubles per SSE2 packet gain little here)
DEFINES = ("NDEBUG", "EIGEN_DONT_VECTORIZE", "BOOST_MPL_LIMIT_LIST_SIZE=30", "BOOST_MPL_LIMIT_VECTOR_SIZE=30",
           "BOOST_MPL_CFG_NO_PREPROCESSED_HEADERS", "BOOST_FUSION_INVOKE_MAX_ARITY=12")


def cmeel_include() -> Path:
    """The include folder of the cmeel prefix (pin's and cmeel-eigen's headers) on sys.path."""
    for entry in sys.path:
        include = Path(entry) / "cmeel.prefix" / "include"
        if (include / "pinocchio").is_dir() and (include / "eigen3").is_dir():
            return include
    raise RuntimeError("biped5 build: no cmeel.prefix/include with pinocchio/ and eigen3/ on sys.path "
                       "(the build requirements pin and cmeel-eigen provide them)")


def compile_kernel(root: Path, output: Path) -> None:
    """Compile the kernel's source under ``root`` into the extension module ``output``."""
    import pybind11

    include = cmeel_include()
    command = [*shlex.split(os.environ.get("CXX", "c++")), "-O2", "-std=c++17", "-fPIC", "-shared",
               "-fvisibility=hidden", *(f"-D{d}" for d in DEFINES), "-I", str(include / "eigen3"),
               "-I", str(include), "-I", pybind11.get_include(), "-I", sysconfig.get_paths()["include"],
               str(root / SOURCE), "-o", str(output)]
    print(f"biped5: compiling {SOURCE} (a few minutes)", file=sys.stderr, flush=True)
    result = subprocess.run(command, capture_output=True, text=True)
    if result.returncode != 0:
        raise RuntimeError(f"biped5 build: compiling {SOURCE} failed:\n{' '.join(command)}\n{result.stderr[-4000:]}")


class KernelBuildHook(BuildHookInterface):
    PLUGIN_NAME = "custom"

    def initialize(self, version: str, build_data: dict) -> None:
        if self.target_name != "wheel":
            return
        root = Path(self.root)
        name = "_kernel" + sysconfig.get_config_var("EXT_SUFFIX")
        if version == "editable":  # the package is imported from the source tree: build it there
            compile_kernel(root, root / "biped5" / name)
        else:
            output = Path(tempfile.mkdtemp(prefix="biped5-kernel-")) / name
            compile_kernel(root, output)
            build_data["force_include"][str(output)] = f"biped5/{name}"
        build_data["pure_python"] = False
        build_data["infer_tag"] = True
