"""The compiled substep loop of the prediction (``[nmpc] kernel = "compiled"``).

``_kernel`` (``_kernel.cpp``, ``_kernel_ssp.cpp``, ``_kernel_dsp.cpp``; built at install by
``hatch_build.py`` against the Pinocchio headers and library the ``pin`` wheel ships) runs one
phase of ``Predictor._integrate`` in C++: the Pinocchio calls, the sensitivity recursion and the
update of every substep (semi-implicit Euler or the midpoint rule), writing into the rollout's arrays.
``Predictor._integrate``'s Python loop is its reference (the tests hold the two together to
1e-9). The C++ model is rebuilt from the Python one's numbers, so a robot file loaded in Python
is the robot the kernel runs.

An install without a C++17 compiler has no ``_kernel``. The default ``kernel = "auto"`` then
runs the Python reference, with a one-line warning; ``"compiled"`` asked for explicitly is an
error that says how to get it.
"""

from __future__ import annotations

import functools
import warnings

import numpy as np

from .errors import ConfigError, ModelError, require

KERNELS = ("python", "compiled")
#: how to get the compiled kernel where the install skipped it
INSTALL_HINT = "install a C++17 compiler (e.g. apt install g++) and reinstall biped5"


def require_known(kernel) -> None:
    """Raise a ConfigError unless ``kernel`` names one of KERNELS."""
    require(kernel in KERNELS, f"kernel must be one of {', '.join(KERNELS)}, got {kernel!r}")


def resolve(kernel) -> str:
    """The kernel of the setting ``kernel`` (one of KERNELS or "auto"): "auto" is "compiled"
    where the extension loads, else "python" (warning once why, and how to get the compiled
    one); the others as given. A ConfigError for any other name."""
    require(kernel in (*KERNELS, "auto"), f"kernel must be one of {', '.join(KERNELS)} or auto, got {kernel!r}")
    if kernel != "auto":
        return kernel
    if available():
        return "compiled"
    _warn_python_kernel()
    return "python"


@functools.cache
def _load():
    """The ``_kernel`` extension's ``Kernel`` class and None, or None and why it cannot be used."""
    import pinocchio  # first: it loads the libpinocchio_default that _kernel links

    try:
        from ._kernel import Kernel, pinocchio_version
    except ModuleNotFoundError:
        return None, "biped5 was installed without a C++17 compiler"
    except ImportError as error:
        return None, f"it does not load: {error}"
    if pinocchio_version != pinocchio.__version__:
        return None, (f"it was built on Pinocchio {pinocchio_version} and this Python runs "
                      f"Pinocchio {pinocchio.__version__}")
    return Kernel, None


@functools.cache
def _warn_python_kernel() -> None:
    warnings.warn(f"biped5: no compiled prediction kernel, {_load()[1]}: kernel 'auto' runs its Python reference "
                  f"(the same predictions up to rounding, slower solves); for the compiled one, {INSTALL_HINT}",
                  RuntimeWarning)


def _kernel_class():
    """The ``_kernel`` extension's ``Kernel`` class, or a ConfigError saying why it cannot be used."""
    kernel_class, problem = _load()
    if kernel_class is None:
        raise ConfigError(f"kernel 'compiled' is not available, {problem}; {INSTALL_HINT}, "
                          "or use kernel = 'auto' or 'python'")
    return kernel_class


def available() -> bool:
    """Whether the compiled kernel loads."""
    return _load()[0] is not None


def compiled_kernel(model):
    """A ``_kernel.Kernel`` on a copy of the Pinocchio ``model``'s numbers: every joint
    revolute about +y (JointModelRY), the swing ankle the frame ``swing_ankle``."""
    kernel_class = _kernel_class()
    names = [model.joints[j].shortname() for j in range(1, model.njoints)]
    if any(name != "JointModelRY" for name in names):
        raise ModelError(f"the compiled kernel needs joints revolute about +y (JointModelRY), got {names}")
    if not model.existFrame("swing_ankle"):
        raise ModelError("the compiled kernel needs the frame 'swing_ankle'")
    joints = range(1, model.njoints)
    parents = np.array([model.parents[j] for j in joints], dtype=np.int32)
    translations = np.array([model.jointPlacements[j].translation for j in joints])
    rotations = np.array([model.jointPlacements[j].rotation.reshape(-1) for j in joints])

    def inertia(I):
        M = I.inertia  # about the centre of mass, as Pinocchio's Symmetric3 (xx, xy, yy, xz, yz, zz)
        return [I.mass, *I.lever, M[0, 0], M[0, 1], M[1, 1], M[0, 2], M[1, 2], M[2, 2]]

    inertias = np.array([inertia(model.inertias[j]) for j in joints])
    frame = model.frames[model.getFrameId("swing_ankle")]
    return kernel_class(parents, translations, rotations, inertias, int(frame.parentJoint),
                        frame.placement.translation, frame.placement.rotation, model.gravity.linear)
