"""The compiled substep loop of the prediction (``[nmpc] kernel = "compiled"``).

``_kernel`` (``_kernel.cpp``, ``_kernel_ssp.cpp``, ``_kernel_dsp.cpp``; built at install
against the Pinocchio headers the ``pin`` wheel ships) runs one phase of ``Predictor._integrate`` in C++: the Pinocchio call, the
sensitivity recursion and the semi-implicit Euler update of every substep, writing into
the rollout's arrays. ``Predictor._integrate``'s Python loop is its reference (the tests
hold the two together to 1e-9). The C++ model is rebuilt from the Python one's numbers,
so a robot file loaded in Python is the robot the kernel runs.
"""

from __future__ import annotations

import numpy as np

from .errors import ConfigError, ModelError, require

KERNELS = ("python", "compiled")


def require_known(kernel) -> None:
    """Raise a ConfigError unless ``kernel`` names one of KERNELS."""
    require(kernel in KERNELS, f"kernel must be one of {', '.join(KERNELS)}, got {kernel!r}")


def _kernel_class():
    """The ``_kernel`` extension's ``Kernel`` class, or a ConfigError saying why it cannot be used."""
    try:
        from ._kernel import Kernel
    except ImportError as error:
        raise ConfigError(f"kernel 'compiled' is not available ({error}); reinstall biped5 with a C++17 "
                          "compiler (pip install .), or use kernel = 'python'") from None
    return Kernel


def available() -> bool:
    """Whether the compiled kernel imports."""
    try:
        _kernel_class()
    except ConfigError:
        return False
    return True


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
