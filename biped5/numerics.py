"""numpy's and OpenBLAS's kernels fixed before numpy loads, so that two x86-64 machines
round the same way where those two libraries decide it.

A walk is a chaotic closed loop: a difference in the last bit of one matrix product grows
into another gait within seconds. Pinocchio and ProxSuite (its portable build, choice C19)
run the same machine code on every x86-64 CPU, but numpy picks its SIMD loops (AVX2,
AVX-512) and OpenBLAS its matrix kernels (Haswell, SkylakeX, ...) from the CPU at import.
So the same code and versions can walk differently on two machines: other kernels round
other last bits, which move the steps and can turn a walk into a fall (choice C35 in
docs/model_choices.md).

``pin_kernels`` (called by ``import biped5``, before biped5 imports numpy) asks both for
the x86-64-v3 level (AVX2, FMA and the rest of that level) that every such CPU of the last
decade has: ``OPENBLAS_CORETYPE=Haswell`` and numpy's AVX-512 loops off
(``NPY_DISABLE_CPU_FEATURES``). It changes nothing where numpy is already imported (import
biped5 first in a notebook, or set the two variables before Python starts), where the user
set a variable already (theirs is kept: an empty value turns that pin off), where
``BIPED5_PIN_KERNELS=0``, or on a CPU whose flags (Linux's /proc/cpuinfo) do not show the
whole level; elsewhere than Linux x86-64 it never applies. On an AVX2 machine these are
the kernels numpy and OpenBLAS choose anyway. ``numeric_platform`` says what a run used;
logs record it, and a rerun from a log says when it differs.

Not every last bit is fixed: glibc's libm picks its own code paths for sin, cos and exp by
CPU (FMA, AVX2), so machines with the same ``numeric_platform`` can walk differently
(docs/robustness.md). Runs are bit for bit on one machine.
"""

from __future__ import annotations

import ctypes
import importlib
import os
import platform
import re
import sys
from importlib import metadata

#: The x86-64-v3 level's CPU flags (/proc/cpuinfo names; numpy's X86_V3 target needs them all).
X86_V3_FLAGS = frozenset({"avx", "avx2", "bmi1", "bmi2", "f16c", "fma", "abm", "movbe", "xsave"})
#: The environment variables ``pin_kernels`` sets (each only where the user has not).
PINNED_VARIABLES = ("OPENBLAS_CORETYPE", "NPY_DISABLE_CPU_FEATURES")
#: Set to 0 to leave numpy's and OpenBLAS's own kernel choice alone.
OPT_OUT = "BIPED5_PIN_KERNELS"
#: The two parts of the numeric platform that decide the last bits (``numeric_platform``).
KERNEL_KEYS = ("machine", "blas_core", "numpy_simd")
#: OpenBLAS's x86-64-v3 kernels (AMD Zen CPUs run the same ones under this name).
BLAS_CORE = "Haswell"
#: numpy's AVX-512 dispatch targets: x86-64-v4 levels from numpy 2.4, single features before.
NUMPY_AVX512 = {True: "X86_V4 AVX512_ICL AVX512_SPR",
                False: "AVX512F AVX512CD AVX512_KNL AVX512_KNM AVX512_SKX AVX512_CLX AVX512_CNL AVX512_ICL "
                       "AVX512_SPR"}


def _cpuinfo(field: str) -> str | None:
    """The first CPU's ``field`` line of /proc/cpuinfo ("flags", "model name"), or None
    where it cannot be read."""
    try:
        with open("/proc/cpuinfo", encoding="ascii", errors="replace") as info:
            for line in info:
                if line.startswith(field):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return None


def cpu_flags() -> frozenset[str]:
    """The CPU's feature flags from /proc/cpuinfo (empty where it cannot be read)."""
    return frozenset((_cpuinfo("flags") or "").split())


def _numpy_has_x86_levels() -> bool:
    """Whether the installed numpy names its dispatch targets X86_V3/X86_V4 (2.4 and later)."""
    try:
        major, minor = (int(part) for part in re.findall(r"\d+", metadata.version("numpy"))[:2])
    except (metadata.PackageNotFoundError, ValueError):
        return True
    return (major, minor) >= (2, 4)


def pin_kernels(environ=None, flags: frozenset[str] | None = None, machine: str | None = None,
                numpy_loaded: bool | None = None) -> dict[str, str]:
    """Set PINNED_VARIABLES (see the module) unless numpy is imported, OPT_OUT is 0, the
    CPU is not x86-64 with the whole x86-64-v3 level, or the variable is set already.
    The arguments default to this process's (``os.environ``, the CPU's flags, the machine,
    numpy in ``sys.modules``). Returns the variables this call set (name -> value)."""
    environ = os.environ if environ is None else environ
    machine = (platform.machine() if machine is None else machine).lower()
    flags = cpu_flags() if flags is None else flags
    numpy_loaded = "numpy" in sys.modules if numpy_loaded is None else numpy_loaded
    if (numpy_loaded or environ.get(OPT_OUT) == "0" or machine not in ("x86_64", "amd64")
            or not X86_V3_FLAGS <= flags):
        return {}
    wanted = dict(zip(PINNED_VARIABLES, (BLAS_CORE, NUMPY_AVX512[_numpy_has_x86_levels()])))
    chosen = {name: value for name, value in wanted.items() if name not in environ}
    environ.update(chosen)
    return chosen


def blas_core() -> str:
    """The kernel set OpenBLAS runs in this process (e.g. "Haswell"); "unknown" where no
    OpenBLAS is loaded, it does not say, or /proc cannot be read. Loads numpy."""
    importlib.import_module("numpy")  # loads its OpenBLAS
    try:
        with open("/proc/self/maps", encoding="utf-8", errors="replace") as maps:
            fields = (line.split(maxsplit=5) for line in maps)
            paths = sorted({f[5].rstrip("\n").removesuffix(" (deleted)") for f in fields
                            if len(f) == 6 and "openblas" in f[5].rsplit("/", 1)[-1]})
        for path in paths:
            library = ctypes.CDLL(path)
            for name in ("scipy_openblas_get_corename64_", "scipy_openblas_get_corename",
                         "openblas_get_corename64_", "openblas_get_corename"):
                function = getattr(library, name, None)
                if function is not None:
                    function.restype = ctypes.c_char_p
                    core = function()
                    return core.decode("ascii", "replace").strip() if core else "unknown"
    except Exception:  # (an odd /proc, a library that will not load: the record says so)
        return "unknown"
    return "unknown"


def numpy_simd() -> list[str]:
    """numpy's dispatch targets this process runs (compiled in, present on the CPU, not
    disabled). Loads numpy."""
    import numpy

    try:
        native = (getattr(numpy, "_core", None) or numpy.core)._multiarray_umath
        features = getattr(native, "__cpu_features__", {})
        return [name for name in getattr(native, "__cpu_dispatch__", []) if features.get(name)]
    except Exception:  # a numpy without these introspection names
        return ["unknown"]


def cpu_model() -> str:
    """The CPU's model name (/proc/cpuinfo, else the platform module's)."""
    return _cpuinfo("model name") or platform.processor() or "unknown"


def numeric_platform() -> dict[str, object]:
    """What decides a run's last bits besides the versions: the machine, the CPU, OpenBLAS's
    kernels and numpy's SIMD targets in this process."""
    return {"machine": platform.machine(), "cpu": cpu_model(), "blas_core": blas_core(), "numpy_simd": numpy_simd()}
