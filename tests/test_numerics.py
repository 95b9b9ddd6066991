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
from biped5.numerics import BLAS_CORE, X86_V3_FLAGS, cpu_flags, numeric_platform, pin_kernels

V3 = frozenset({"sse2", *X86_V3_FLAGS})
PINNED = ("OPENBLAS_CORETYPE", "NPY_DISABLE_CPU_FEATURES")


def test_an_avx2_cpu_gets_both_variables_before_numpy():
    environ = {}
    chosen = pin_kernels(environ, flags=V3, machine="x86_64", numpy_loaded=False)
    assert chosen == environ and environ["OPENBLAS_CORETYPE"] == BLAS_CORE
    assert "AVX512" in environ["NPY_DISABLE_CPU_FEATURES"]


@pytest.mark.parametrize("case", ("users_own", "numpy_loaded", "no_avx2", "arm"))
def test_nothing_is_pinned_where_it_would_not_hold_or_is_not_ours(case):
    environ = {"OPENBLAS_CORETYPE": "Sandybridge"} if case == "users_own" else {}
    flags = V3 - {"avx2"} if case == "no_avx2" else V3
    chosen = pin_kernels(environ, flags=flags, machine="aarch64" if case == "arm" else "x86_64",
                         numpy_loaded=case == "numpy_loaded")
    if case == "users_own":  # theirs kept, the other one set
        assert environ["OPENBLAS_CORETYPE"] == "Sandybridge" and set(chosen) == {"NPY_DISABLE_CPU_FEATURES"}
    else:
        assert chosen == {} and environ == {}


def _platform_of_fresh_process(extra_env: dict[str, str]) -> dict:
    env = {k: v for k, v in os.environ.items() if k not in PINNED}
    env.update(extra_env)
    code = "import biped5, json; from biped5.numerics import numeric_platform; print(json.dumps(numeric_platform()))"
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True).stdout
    return json.loads(out)


@pytest.mark.skipif(platform.machine().lower() not in ("x86_64", "amd64") or not X86_V3_FLAGS <= cpu_flags(),
                    reason="the pin applies to x86-64 CPUs with AVX2 and FMA")
def test_import_biped5_first_runs_openblas_haswell_kernels_and_no_avx512_loops():
    fresh = _platform_of_fresh_process({})
    if fresh["blas_core"] == "unknown":
        pytest.skip("numpy's BLAS is not an OpenBLAS that names its kernels")
    assert fresh["blas_core"] == BLAS_CORE
    assert not any("512" in name or name == "X86_V4" for name in fresh["numpy_simd"])
    # a user's own choice is kept (and it is a real switch: OpenBLAS reports what it runs)
    assert _platform_of_fresh_process({"OPENBLAS_CORETYPE": "Sandybridge"})["blas_core"] == "Sandybridge"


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


@pytest.mark.parametrize("logged", ("same", "other_cpu", "none"))
def test_a_rerun_from_a_log_says_when_the_kernels_differ(tmp_path, capsys, logged):
    made_on = {"same": numeric_platform(), "none": None,
               "other_cpu": {**numeric_platform(), "blas_core": "SkylakeX", "numpy_simd": ["X86_V3", "X86_V4"]}}
    path = _log_with_platform(tmp_path, made_on[logged])
    capsys.readouterr()
    assert main(["walk", "--quiet", "--config-from", str(path)]) == 0
    err = capsys.readouterr().err
    if logged == "other_cpu":
        assert "other numeric kernels" in err and "'SkylakeX' -> " in err
    else:  # the same kernels, or a log from before they were recorded: no note
        assert "numeric kernels" not in err


def test_import_biped5_leaves_numpy_unloaded_so_the_pin_can_apply():
    code = "import sys, biped5; print('numpy' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "False"
