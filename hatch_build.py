"""Build hook: compiles ``biped5/_kernel*.cpp`` (the compiled prediction kernel, ``biped5.kernel``)
into the wheel's ``biped5/_kernel`` extension, against the Pinocchio headers and library of the
``pin`` wheel, the Eigen headers of ``cmeel-eigen`` and pybind11 (all build requirements in
pyproject.toml). The dynamics are the compiled code of ``libpinocchio_default`` (the library
the ``pinocchio`` module runs too): ABA and its derivatives by the headers' ``extern template``
declarations (``PINOCCHIO_ENABLE_TEMPLATE_INSTANTIATION``), constraintDynamics and its derivatives
by declarations in ``_kernel_dsp.cpp`` (GCC instantiates those inline templates despite an extern
template). So little of Pinocchio is compiled here: the three sources build quickly, side by side.

Needs Linux and a C++17 compiler that finds ``Python.h`` (``$CXX``, else ``c++``). Without them
(or with ``CXX=false``) the hook skips the kernel, says so once, and the wheel is pure Python:
biped5 then runs on the kernel's Python reference (``[nmpc] kernel = "auto"``).
"""

from __future__ import annotations

import ctypes
import os
import shlex
import shutil
import subprocess
import sys
import sysconfig
import tempfile
from collections.abc import Mapping
from pathlib import Path

try:
    from hatchling.builders.hooks.plugin.interface import BuildHookInterface
except ImportError:  # imported outside a build (tests/test_build.py): the functions only
    BuildHookInterface = object

SOURCES = tuple(Path("biped5") / f"_kernel{part}.cpp" for part in ("_dsp", "_ssp", ""))  # the slowest first
# As Pinocchio's CMake package (pinocchioTargets.cmake) sets them for users of pinocchio_default:
# the four BOOST_ ones and the extern templates. Eigen: no SIMD in the kernel's own loops (they
# peel on the data's address, and results that depend on where malloc put an array are what C19
# removed from ProxSuite), but the library's 16-byte alignment (the pin wheels' SSE2/NEON
# default), which EIGEN_DONT_VECTORIZE alone drops: Data, Motion, ... would then have another
# layout than the library's (pinocchio::Data 6776 bytes instead of 6800) and the library's code
# would write past them.
DEFINES = ("NDEBUG", "PINOCCHIO_ENABLE_TEMPLATE_INSTANTIATION", "EIGEN_DONT_VECTORIZE", "EIGEN_MAX_ALIGN_BYTES=16",
           "EIGEN_MAX_STATIC_ALIGN_BYTES=16", "BOOST_MPL_LIMIT_LIST_SIZE=30", "BOOST_MPL_LIMIT_VECTOR_SIZE=30",
           "BOOST_MPL_CFG_NO_PREPROCESSED_HEADERS", "BOOST_FUSION_INVOKE_MAX_ARITY=12")
LIBRARY = "pinocchio_default"
# the wheel's biped5/ and the pin wheel's cmeel.prefix/ are both in site-packages (the pinocchio
# module finds the library from its own folder the same way)
RUNPATH = "$ORIGIN/../cmeel.prefix/lib"
PROBE = "#include <Python.h>\n#include <optional>\nint main() { return std::optional<int>(0).value(); }\n"


def compiler_command(environ: Mapping[str, str] = os.environ) -> list[str]:
    """The C++ compiler command: ``$CXX``, else ``c++``."""
    return shlex.split(environ.get("CXX", "c++")) or ["c++"]


def build_problem(environ: Mapping[str, str] = os.environ, platform: str = sys.platform) -> str | None:
    """Why the kernel cannot be built here (not Linux, whose linker flags and libpinocchio_default.so
    the build uses; or the compiler does not run, or does not compile a C++17 file that includes
    ``Python.h``), or None if it can."""
    if not platform.startswith("linux"):
        return f"the kernel's build is Linux-only, this is {platform}"
    command = compiler_command(environ)
    probe = [*command, "-std=c++17", "-fsyntax-only", "-x", "c++", "-I", sysconfig.get_paths()["include"], "-"]
    try:
        result = subprocess.run(probe, input=PROBE, capture_output=True, text=True, timeout=120)
    except (OSError, subprocess.TimeoutExpired) as error:
        return f"`{shlex.join(command)}` does not run ({error})"
    if result.returncode != 0:
        errors = [line for line in result.stderr.splitlines() if line.strip()][:3]
        return f"`{shlex.join(command)}` does not compile a C++17 file that includes Python.h (" + (
            "; ".join(errors) or f"exit status {result.returncode}") + ")"
    return None


def skip_message(problem: str) -> str:
    """What the build says, once, when it skips the compiled kernel."""
    return (f"biped5: the compiled prediction kernel is skipped ({problem}). biped5 runs on the kernel's "
            "Python reference (the same predictions up to rounding, slower solves). For the compiled kernel (Linux), "
            "install a C++17 compiler (e.g. `apt install g++`; `python3-dev` too if Python.h is missing) and "
            "reinstall biped5.")


def cmeel_prefix() -> Path:
    """The cmeel prefix on sys.path with pin's headers and library and cmeel-eigen's headers."""
    for entry in sys.path:
        prefix = Path(entry) / "cmeel.prefix"
        if ((prefix / "include" / "pinocchio").is_dir() and (prefix / "include" / "eigen3").is_dir()
                and (prefix / "lib" / f"lib{LIBRARY}.so").is_file()):
            return prefix
    raise RuntimeError(f"biped5 build: no cmeel.prefix with include/pinocchio/, include/eigen3/ and "
                       f"lib/lib{LIBRARY}.so on sys.path (the build requirements pin and cmeel-eigen provide them)")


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
        raise RuntimeError("biped5 build: compiling the kernel failed (CXX=false installs biped5 without it):\n"
                           + "\n".join(failed))


def compile_kernel(root: Path, output: Path, environ: Mapping[str, str] = os.environ,
                   runpaths: tuple[str, ...] = (RUNPATH,)) -> None:
    """Compile the kernel's sources under ``root`` into the extension module ``output``, linked
    to libpinocchio_default, which it finds at run time in ``runpaths``."""
    import pybind11

    prefix = cmeel_prefix()
    compiler = compiler_command(environ)
    flags = ["-O2", "-std=c++17", "-fPIC", "-fvisibility=hidden", *(f"-D{d}" for d in DEFINES),
             "-I", str(prefix / "include" / "eigen3"), "-I", str(prefix / "include"), "-I", pybind11.get_include(),
             "-I", sysconfig.get_paths()["include"]]
    objects = output.parent / "objects"
    objects.mkdir(parents=True, exist_ok=True)
    built = [objects / (source.stem + ".o") for source in SOURCES]
    print(f"biped5: compiling {', '.join(map(str, SOURCES))}", file=sys.stderr, flush=True)
    _run([[*compiler, *flags, "-c", str(root / source), "-o", str(obj)] for source, obj in zip(SOURCES, built)])
    library = prefix / "lib"
    _run([[*compiler, "-shared", *map(str, built), "-o", str(output), "-L", str(library), f"-l{LIBRARY}",
           f"-Wl,-rpath-link,{library}", *(f"-Wl,-rpath,{path}" for path in runpaths)]])
    try:  # as the import will: a Pinocchio symbol the library lacks fails the build, not a walk
        ctypes.CDLL(str(library / f"lib{LIBRARY}.so"), mode=ctypes.RTLD_GLOBAL)
        ctypes.CDLL(str(output))
    except OSError as error:
        raise RuntimeError(f"biped5 build: the compiled kernel does not load against lib{LIBRARY} ({error}); "
                           "CXX=false installs biped5 without it") from None


def add_kernel(root: Path, version: str, build_data: dict, environ: Mapping[str, str] = os.environ) -> bool:
    """Build the kernel into the wheel (``version`` "editable": into the source tree, which the
    package is imported from) and mark the wheel platform-specific; or, where it cannot be built
    (``build_problem``), say so once and leave a pure-Python wheel (and no stale kernel in the
    source tree). Whether the kernel was built."""
    name = "_kernel" + sysconfig.get_config_var("EXT_SUFFIX")
    problem = build_problem(environ)
    if problem is not None:
        print(skip_message(problem), file=sys.stderr, flush=True)
        if version == "editable":
            (root / "biped5" / name).unlink(missing_ok=True)
        return False
    output = Path(tempfile.mkdtemp(prefix="biped5-kernel-")) / name
    if version == "editable":  # not in site-packages: also the target environment's (pip builds on its Python)
        target = Path(sysconfig.get_paths()["platlib"]) / "cmeel.prefix" / "lib"
        compile_kernel(root, output, environ, (RUNPATH, str(target)))
        shutil.copy2(output, root / "biped5" / name)
    else:
        compile_kernel(root, output, environ)
        build_data["force_include"][str(output)] = f"biped5/{name}"
    build_data["pure_python"] = False
    build_data["infer_tag"] = True
    return True


class KernelBuildHook(BuildHookInterface):
    PLUGIN_NAME = "custom"

    def initialize(self, version: str, build_data: dict) -> None:
        if self.target_name == "wheel":
            add_kernel(Path(self.root), version, build_data)
