"""The build hook (hatch_build.py) without a C++ compiler: it skips the compiled kernel, says so
once and leaves a pure-Python wheel, so ``pip install`` succeeds anywhere. The hook's functions
as the build calls them, without a pip install."""

from __future__ import annotations

import importlib.util
import shutil
import sys
import sysconfig
from pathlib import Path

import pytest

from biped5.errors import ConfigError

ROOT = Path(__file__).resolve().parents[1]
NO_COMPILER = {"CXX": "false"}


@pytest.fixture(scope="module")
def hook():
    spec = importlib.util.spec_from_file_location("hatch_build", ROOT / "hatch_build.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_cxx_false_a_missing_compiler_and_another_os_are_no_build(hook):
    assert "`false` does not compile" in hook.build_problem(NO_COMPILER, "linux")
    assert "does not run" in hook.build_problem({"CXX": str(ROOT / "no-such-compiler")}, "linux")
    assert "Linux-only" in hook.build_problem({}, "darwin")


@pytest.mark.skipif(shutil.which("c++") is None or not sys.platform.startswith("linux"), reason="no c++ on Linux")
def test_the_default_compiler_passes_the_probe(hook):
    assert hook.build_problem({}) is None


def test_without_a_compiler_the_wheel_is_pure_python_and_the_build_says_so_once(hook, tmp_path, capsys):
    build_data = {"force_include": {}, "pure_python": True, "infer_tag": False}
    assert not hook.add_kernel(tmp_path, "standard", build_data, NO_COMPILER)
    assert build_data == {"force_include": {}, "pure_python": True, "infer_tag": False}
    err = capsys.readouterr().err
    assert err.count("biped5: the compiled prediction kernel is skipped") == 1
    assert "Python reference" in err and "apt install g++" in err and "reinstall biped5" in err


def test_an_editable_install_without_a_compiler_drops_the_kernel_an_earlier_one_built(hook, tmp_path):
    stale = tmp_path / "biped5" / ("_kernel" + sysconfig.get_config_var("EXT_SUFFIX"))
    stale.parent.mkdir()
    stale.write_bytes(b"")
    assert not hook.add_kernel(tmp_path, "editable", {"force_include": {}}, NO_COMPILER)
    assert not stale.exists()  # else biped5 would import it from the source tree


@pytest.fixture
def no_extension(monkeypatch):
    """biped5.kernel as on an install without the compiled kernel."""
    from biped5 import kernel

    monkeypatch.setattr(kernel, "_load", lambda: (None, "biped5 was installed without a C++17 compiler"))
    kernel._warn_python_kernel.cache_clear()
    yield kernel
    kernel._warn_python_kernel.cache_clear()


def test_without_the_extension_the_default_kernel_is_the_python_reference_and_says_so(no_extension):
    from biped5.model import load_model
    from biped5.nmpc import NmpcConfig

    with pytest.warns(RuntimeWarning, match="installed without a C[+][+]17 compiler: kernel 'auto' runs its Python"):
        assert NmpcConfig().kernel == "python"  # what the run uses and its log records
    assert NmpcConfig(kernel="python").kernel == "python"
    with pytest.raises(ConfigError, match="kernel 'compiled' is not available.*install a C[+][+]17 compiler"):
        no_extension.compiled_kernel(load_model().model)


def test_with_the_extension_the_default_kernel_is_the_compiled_one():
    from biped5.kernel import available
    from biped5.nmpc import NmpcConfig

    assert NmpcConfig().kernel == ("compiled" if available() else "python")
