"""Build hook: compiles ``biped5/_kernel*.cpp`` (the compiled prediction kernel, ``biped5.kernel``)
into the wheel's ``biped5/_kernel`` extension, against the Pinocchio headers of the ``pin``
wheel, the Eigen headers of ``cmeel-eigen`` and pybind11 (all three build requirements in
pyproject.toml). Header-only Pinocchio: nothing is linked but Python itself. Needs a C++17
compiler (``$CXX``, else ``c++``); takes a few minutes (Pinocchio's templates: the three
sources are compiled side by side, then linked).
"""

from __future__ import annotations

import os
import shlex
import shutil
import subprocess
import sys
import sysconfig
import tempfile
from pathlib import Path

from hatchling.builders.hooks.plugin.interface import BuildHookInterface

SOURCES = tuple(Path("biped5") / f"_kernel{part}.cpp" for part in ("_dsp", "_ssp", ""))  # the slowest first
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


def _run(commands: list[list[str]]) -> None:
    """Run the commands side by side; raise with the compiler's message if one fails."""
    processes = [(command, subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True))
                 for command in commands]
    failed = []
    for command, process in processes:
        _, stderr = process.communicate()
        if process.returncode != 0:  # the errors first: Pinocchio's warnings fill the rest
            errors = [line for line in stderr.splitlines() if ": error:" in line][:20]
            failed.append("\n".join([" ".join(command), *errors, stderr[-2000:]]))
    if failed:
        raise RuntimeError("biped5 build: compiling the kernel failed:\n" + "\n".join(failed))


def compile_kernel(root: Path, output: Path) -> None:
    """Compile the kernel's sources under ``root`` into the extension module ``output``."""
    import pybind11

    include = cmeel_include()
    compiler = shlex.split(os.environ.get("CXX", "c++"))
    flags = ["-O2", "-std=c++17", "-fPIC", "-fvisibility=hidden", *(f"-D{d}" for d in DEFINES),
             "-I", str(include / "eigen3"), "-I", str(include), "-I", pybind11.get_include(),
             "-I", sysconfig.get_paths()["include"]]
    objects = output.parent / "objects"
    objects.mkdir(parents=True, exist_ok=True)
    built = [objects / (source.stem + ".o") for source in SOURCES]
    print(f"biped5: compiling {', '.join(map(str, SOURCES))} (a few minutes)", file=sys.stderr, flush=True)
    _run([[*compiler, *flags, "-c", str(root / source), "-o", str(obj)] for source, obj in zip(SOURCES, built)])
    _run([[*compiler, "-shared", *map(str, built), "-o", str(output)]])


class KernelBuildHook(BuildHookInterface):
    PLUGIN_NAME = "custom"

    def initialize(self, version: str, build_data: dict) -> None:
        if self.target_name != "wheel":
            return
        root = Path(self.root)
        name = "_kernel" + sysconfig.get_config_var("EXT_SUFFIX")
        output = Path(tempfile.mkdtemp(prefix="biped5-kernel-")) / name
        compile_kernel(root, output)
        if version == "editable":  # the package is imported from the source tree: put it there
            shutil.copy2(output, root / "biped5" / name)
        else:
            build_data["force_include"][str(output)] = f"biped5/{name}"
        build_data["pure_python"] = False
        build_data["infer_tag"] = True
