"""The compile cache: background builds, corrupt files, failed compiles, concurrent processes."""

from __future__ import annotations

import logging
import os
import shutil
import subprocess
import sys

import casadi as ca
import numpy as np
import pytest

from hrmopt import _codegen_worker as worker
from hrmopt import codegen
from hrmopt.codegen import background_function, compiled_function


def _function(expr: str = "sumsqr") -> ca.Function:
    """A small function named like every other one here: only its expression differs."""
    x = ca.SX.sym("x", 2)
    out = ca.sumsqr(x) if expr == "sumsqr" else ca.sum1(x)
    return ca.Function("hrmopt_test_fn", [x], [out])


@pytest.fixture
def cache(tmp_path, monkeypatch):
    """An empty cache, and no memory of this process's earlier builds."""
    monkeypatch.setenv("HRMOPT_CACHE", str(tmp_path))
    monkeypatch.setattr(codegen, "_BUILDS", {})
    return tmp_path


def _leftovers(folder):
    """Anything in the cache but libraries and their checksums: sources, temporary files, locks, messages."""
    return sorted(p.name for p in folder.iterdir() if p.is_dir() or p.suffix not in (".so", ".sha256"))


def test_background_build_swaps_in_the_compiled_function(cache):
    fn = _function()
    later = background_function(fn)
    assert later.function is fn or later.is_compiled  # usable at once, whatever the compile's progress
    assert later.wait(timeout_s=120)
    assert later.function is not fn and float(later.function([3.0, 4.0])) == 25.0
    assert worker.library_is_valid(later.library) and _leftovers(cache) == []
    assert background_function(_function()).is_compiled  # the next user loads it from the cache


def test_corrupt_library_is_not_loaded_and_is_rebuilt(cache):
    fn = _function()
    lib = background_function(fn).library
    assert compiled_function(fn) is not fn
    size = lib.stat().st_size
    with open(lib, "r+b") as f:  # a partial file under the library's name
        f.truncate(size // 2)
    assert not worker.library_is_valid(lib)
    worker.lock_path(lib).write_text(worker.lock_owner())  # as if this process were rebuilding it
    later = background_function(fn)
    assert later.function is fn and not later.is_compiled  # waits for the build, never loads the partial file
    worker.lock_path(lib).unlink()
    codegen._BUILDS.clear()
    fast = compiled_function(fn)  # rebuilt, replaced by rename
    assert fast is not fn and float(fast([3.0, 4.0])) == 25.0
    assert worker.library_is_valid(lib) and lib.stat().st_size == size


def test_library_that_computes_something_else_is_not_used(cache, caplog):
    good, other = _function("sumsqr"), _function("sum")
    src = background_function(good).library
    assert compiled_function(good) is not good
    dst = background_function(other).library  # same name and signature, another expression
    codegen._BUILDS.clear()
    for a, b in ((src, dst), (worker.checksum_path(src), worker.checksum_path(dst))):
        shutil.copyfile(a, b)
    with caplog.at_level(logging.WARNING, logger="hrmopt.codegen"):
        assert compiled_function(other) is other
    assert "differ from the interpreted" in caplog.text


def test_failed_compile_falls_back_with_a_warning(cache, monkeypatch, caplog):
    monkeypatch.setenv("CC", str(cache / "no-such-compiler"))
    fn = _function()
    with caplog.at_level(logging.WARNING, logger="hrmopt.codegen"):
        later = background_function(fn)
        assert not later.wait(timeout_s=120)
    assert later.function is fn and float(later.function([3.0, 4.0])) == 25.0
    assert "compiling hrmopt_test_fn failed" in caplog.text
    assert not any(p.suffix == ".so" for p in cache.iterdir())
    assert _leftovers(cache) == [worker.error_path(later.library).name]  # the compiler's message


def test_concurrent_processes_leave_one_valid_library(cache):
    script = ("import casadi as ca; from hrmopt.codegen import compiled_function; x = ca.SX.sym('x', 2); "
              "f = compiled_function(ca.Function('hrmopt_test_fn', [x], [ca.sumsqr(x)])); "
              "print(f.class_name(), float(f([3.0, 4.0])))")
    env = {**os.environ, "HRMOPT_CACHE": str(cache)}
    procs = [subprocess.Popen([sys.executable, "-c", script], env=env, stdout=subprocess.PIPE, text=True)
             for _ in range(3)]
    outs = [p.communicate(timeout=300)[0].split() for p in procs]
    assert all(p.returncode == 0 for p in procs)
    assert all(o == ["External", "25.0"] for o in outs)  # every process ends with the compiled function
    libs = [p for p in cache.iterdir() if p.suffix == ".so"]
    assert len(libs) == 1 and worker.library_is_valid(libs[0]) and _leftovers(cache) == []


def test_buffered_function_compiles_after_its_calls_and_keeps_its_values(cache):
    """BufferedLater: interpreted at once, compiled in the background after `compile_after` calls, same values."""
    x = ca.SX.sym("x", 3, 2)
    fn = ca.Function("hrmopt_test_buffered", [x, ca.SX.sym("y")], [ca.vec(x) * 2.0, ca.sumsqr(x)])
    call = codegen.BufferedLater(fn, compile_after=2)
    data = [float(v) for v in range(6)]
    first = [o.copy() for o in call(np.array(data), np.zeros(1))]  # column-major, flat
    np.testing.assert_allclose(first[0], 2.0 * np.array(data))
    assert first[1][0] == sum(v * v for v in data) and not call.is_compiled
    call(np.array(data), np.zeros(1))  # the second call starts the build
    assert call.compile(wait=True) and call.is_compiled
    np.testing.assert_allclose(call(np.array(data), np.zeros(1))[0], first[0])
    assert not codegen.BufferedLater(fn, compile_after=None).compile()  # never compiles
