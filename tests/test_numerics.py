"""biped5.numerics: the kernels pinned before numpy loads, and what a run records of them."""

import json
import os
import platform
import subprocess
import sys

import numpy as np
import pytest

from biped5.cli import main
from biped5.log import WalkLog
import biped5.numerics as numerics
from biped5.numerics import (BLAS_CORE, OPT_OUT, PINNED_VARIABLES, X86_V3_FLAGS, cpu_flags, numeric_platform,
                             pin_kernels)

V3 = frozenset({"sse2", *X86_V3_FLAGS})
ON_X86_V3 = platform.machine().lower() in ("x86_64", "amd64") and X86_V3_FLAGS <= cpu_flags()


def test_an_avx2_cpu_gets_both_variables_before_numpy():
    environ = {}
    chosen = pin_kernels(environ, flags=V3, machine="x86_64", numpy_loaded=False)
    assert chosen == environ and environ["OPENBLAS_CORETYPE"] == BLAS_CORE
    assert "AVX512" in environ["NPY_DISABLE_CPU_FEATURES"]


@pytest.mark.parametrize("case", ("users_own", "numpy_loaded", "no_avx2", "no_movbe", "arm", "opt_out"))
def test_nothing_is_pinned_where_it_would_not_hold_or_is_not_ours(case):
    environ = {"users_own": {"OPENBLAS_CORETYPE": "Sandybridge"}, "opt_out": {OPT_OUT: "0"}}.get(case, {})
    flags = V3 - {case[3:]} if case.startswith("no_") else V3
    chosen = pin_kernels(environ, flags=flags, machine="aarch64" if case == "arm" else "x86_64",
                         numpy_loaded=case == "numpy_loaded")
    if case == "users_own":  # theirs kept, the other one set
        assert environ["OPENBLAS_CORETYPE"] == "Sandybridge" and set(chosen) == {"NPY_DISABLE_CPU_FEATURES"}
    else:
        assert chosen == {} and environ == ({OPT_OUT: "0"} if case == "opt_out" else {})


def _platform_of_fresh_process(extra_env: dict[str, str]) -> dict:
    """numeric_platform() of a new interpreter that imports biped5 first, with numpy's
    ImportWarnings as errors (a disabled target the installed numpy does not know warns)."""
    env = {k: v for k, v in os.environ.items() if k not in (*PINNED_VARIABLES, OPT_OUT)}
    env.update(extra_env)
    code = ("import biped5, json, numpy; from biped5.numerics import numeric_platform; "
            "blas = numpy.__config__.CONFIG['Build Dependencies']['blas'].get('openblas configuration', ''); "
            "print(json.dumps({**numeric_platform(), 'dynamic_arch': 'DYNAMIC_ARCH' in blas}))")
    out = subprocess.run([sys.executable, "-W", "error::ImportWarning", "-c", code], env=env, capture_output=True,
                         text=True, check=True).stdout
    return json.loads(out)


@pytest.mark.skipif(not ON_X86_V3, reason="the pin applies to x86-64-v3 CPUs")
def test_import_biped5_first_runs_openblas_haswell_kernels_and_no_avx512_loops():
    fresh = _platform_of_fresh_process({})
    assert not any("512" in name or name == "X86_V4" for name in fresh["numpy_simd"])
    if fresh["blas_core"] == "unknown" or not fresh["dynamic_arch"]:
        pytest.skip("numpy's BLAS is not an OpenBLAS that chooses and names its kernels")
    assert fresh["blas_core"] == BLAS_CORE
    # a user's own choice is kept (and it is a real switch: OpenBLAS reports what it runs)
    assert _platform_of_fresh_process({"OPENBLAS_CORETYPE": "Sandybridge"})["blas_core"] == "Sandybridge"


def test_the_disabled_numpy_targets_are_ones_the_installed_numpy_dispatches():
    """A name numpy does not know would only warn, and pin nothing."""
    native = np._core._multiarray_umath if hasattr(np, "_core") else np.core._multiarray_umath
    names = numerics.NUMPY_AVX512[numerics._numpy_has_x86_levels()].split()
    assert set(names) <= set(native.__cpu_dispatch__)


def test_numeric_platform_degrades_to_unknown_where_proc_cannot_be_read(monkeypatch):
    def refuse(*args, **kwargs):
        raise OSError("no /proc here")

    monkeypatch.setattr(numerics, "open", refuse, raising=False)
    assert numerics.blas_core() == "unknown" and numerics.cpu_model()
    assert numerics.cpu_flags() == frozenset()


def _log_with_platform(tmp_path, platform_meta):
    """A short walk's log, its recorded platform replaced (None: removed)."""
    path = tmp_path / "w.npz"
    assert main(["walk", "--quiet", "--duration", "0.06", "--log", str(path)]) == 0
    log = WalkLog.load(path)
    assert log.meta["platform"] == numeric_platform()
    with np.load(path, allow_pickle=False) as data:
        arrays = {key: data[key] for key in data.files}
    meta = json.loads(str(arrays["meta_json"]))
    meta.pop("platform")
    if platform_meta is not None:
        meta["platform"] = platform_meta
    arrays["meta_json"] = np.array(json.dumps(meta))
    np.savez(path, **arrays)
    return path


@pytest.mark.parametrize("logged", ("same", "other_kernels", "other_cpu_model", "none"))
def test_a_rerun_from_a_log_says_when_the_kernels_differ(tmp_path, capsys, logged):
    made_on = {"same": numeric_platform(), "none": None,
               "other_kernels": {**numeric_platform(), "blas_core": "SkylakeX", "numpy_simd": ["X86_V3", "X86_V4"]},
               "other_cpu_model": {**numeric_platform(), "cpu": "Another CPU"}}
    path = _log_with_platform(tmp_path, made_on[logged])
    capsys.readouterr()
    assert main(["walk", "--quiet", "--config-from", str(path)]) == 0
    err = capsys.readouterr().err
    if logged == "other_kernels":
        assert "other numeric kernels" in err and "blas_core 'SkylakeX' there" in err
    else:  # the same kernels (on any CPU model), or a log from before they were recorded: no note
        assert "numeric kernels" not in err


def test_import_biped5_leaves_numpy_unloaded_so_the_pin_can_apply():
    code = "import sys, biped5; print('numpy' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "False"
