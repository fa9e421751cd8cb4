"""C code generation for CasADi functions and solvers, compiled once and cached on disk.

CasADi generates C for a function (or for the functions an Ipopt ``nlpsol``
calls: objective, constraints, their Jacobian, the Lagrangian's Hessian); the
system compiler (``$CC``, default ``gcc``) turns it into a shared library that
is loaded back. Libraries are cached in ``$HRMOPT_CACHE`` (default
``~/.cache/hrmopt``), keyed by a hash of the serialized function (of the
generated C for a solver), the CasADi version, the compiler and its flags, so
each distinct function compiles once per machine.

Compiling takes seconds (about 15 s for the inspection SQP's function), so a
:class:`CompiledLater` hands out the interpreted function at once and leaves
code generation and compiling to a detached, low-priority process; its
:attr:`~CompiledLater.function` becomes the compiled one as soon as the library
is in the cache (in this process, or in a later one if this one exits first).
:func:`compiled_function` and :func:`compiled_nlpsol` wait for it instead.
Whatever the path, a failed compile keeps the interpreted function (a warning
is logged), a library is written under a temporary name and renamed, and it is
loaded only if it matches its recorded SHA-256 (and, for a function,
reproduces the interpreted one on a probe input):
see :mod:`hrmopt._codegen_worker` for the cache protocol.
"""

from __future__ import annotations

import hashlib
import logging
import os
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any, Callable

import casadi as ca
import numpy as np

from . import _codegen_worker as worker

log = logging.getLogger(__name__)

#: Optimisation flags: -O1 compiles about 2.5x faster than -O2 and runs as fast here.
FLAGS = ("-O1",)
#: Relative tolerance of the probe comparing a loaded library with the interpreted function.
PROBE_RTOL = 1e-9
_POLL_S = 0.1  # period of the checks for a library another process is building [s]


def cache_dir() -> Path:
    """Folder of the compiled libraries (``$HRMOPT_CACHE`` or ``~/.cache/hrmopt``)."""
    return Path(os.environ.get("HRMOPT_CACHE", Path.home() / ".cache" / "hrmopt"))


def _library(name: str, source: bytes) -> Path:
    """Cache path of the library built from ``source`` (by this CasADi and compiler, with :data:`FLAGS`)."""
    digest = hashlib.sha1(source + " ".join([ca.CasadiMeta.version(), _compiler(), *FLAGS]).encode()).hexdigest()[:16]
    return cache_dir() / f"{name}_{digest}.so"


def _nlpsol_source(solver: ca.Function, folder: Path) -> Path:
    cwd = os.getcwd()
    os.chdir(folder)  # generate_dependencies writes into the working directory
    try:
        solver.generate_dependencies("nlp.c")
    finally:
        os.chdir(cwd)
    return folder / "nlp.c"


def _probe_matches(compiled: ca.Function, interpreted: ca.Function) -> bool:
    """The two functions agree (to :data:`PROBE_RTOL`) on one fixed, generic input."""
    args = [ca.DM(interpreted.sparsity_in(i), np.linspace(0.1, 0.9, interpreted.nnz_in(i)) * (1 + i))
            for i in range(interpreted.n_in())]
    want, got = interpreted.call(args), compiled.call(args)
    return all(np.allclose(np.array(g), np.array(w), rtol=PROBE_RTOL, atol=PROBE_RTOL, equal_nan=True)
               for g, w in zip(got, want))


class _Build:
    """The build of one library, as this process sees it: one per library path (:func:`_build_for`).

    ``status()`` is ``"ready"`` (the cache holds a valid library), ``"pending"``
    (this process's worker, or another process's, is compiling) or ``"failed"``.
    """

    def __init__(self, name: str, library: Path, source: bytes, suffix: str,
                 fallback: str = "the interpreted function") -> None:
        self.name, self.library, self.fallback = name, library, fallback
        self.compile_time_s = 0.0  #: Wall time of this process's compile [s] (0 if it did not compile).
        self._process: subprocess.Popen[bytes] | None = None
        self._state = "ready" if worker.library_is_valid(library) else "pending"
        self._next_check_s = 0.0
        self._started_s = time.monotonic()
        self._mutex = threading.Lock()
        if self._state == "pending":
            self._start(source, suffix)

    def _start(self, source: bytes, suffix: str) -> None:
        """Start the detached worker, unless another process is building the same library."""
        lib = self.library
        lib.parent.mkdir(parents=True, exist_ok=True)
        lock = worker.lock_path(lib)
        for _ in range(2):
            try:
                fd = os.open(lock, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
                break
            except FileExistsError:
                if worker.lock_is_fresh(lib):
                    log.info("another process is compiling %s to C; interpreted until it is ready", self.name)
                    return
                lock.unlink(missing_ok=True)  # stale: its worker died or timed out
        else:
            return  # lost the race for a stale lock: the winner builds
        os.write(fd, worker.lock_owner().encode())
        os.close(fd)
        source_file = lib.with_name(f"{lib.name}.{os.getpid()}{suffix}")
        source_file.write_bytes(source)
        # -P: the worker's folder is not put on sys.path (no hrmopt module shadows the standard library).
        cmd = [sys.executable, "-P", worker.__file__, str(source_file), str(lib), _compiler(), *FLAGS]
        try:
            self._process = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                                             stderr=subprocess.DEVNULL, start_new_session=True)
        except OSError as exc:
            lock.unlink(missing_ok=True)
            source_file.unlink(missing_ok=True)
            self._fail(str(exc))
            return
        log.info("compiling %s to C in the background (once per machine, cached in %s); "
                 "interpreted until it is ready", self.name, lib.parent)

    def status(self) -> str:
        """``"ready"``, ``"pending"`` or ``"failed"``, after taking in a finished build."""
        if self._state != "pending":
            return self._state
        with self._mutex:
            return self._update()

    def _update(self) -> str:
        if self._state != "pending":
            return self._state
        proc = self._process
        if proc is not None:
            code = proc.poll()
            if code is None:
                return self._state
            self._process = None
            self.compile_time_s = time.monotonic() - self._started_s
            if code != 0:
                try:
                    reason = worker.error_path(self.library).read_text().strip().splitlines()[-1]
                except (OSError, IndexError):
                    reason = f"exit code {code}"
                self._fail(reason)
                return self._state
            self._next_check_s = 0.0  # built: check the cache now
        now = time.monotonic()  # (another process's build: now and then)
        if now >= self._next_check_s:
            self._next_check_s = now + 0.5
            valid = worker.library_is_valid(self.library)
            if not valid and not worker.lock_is_fresh(self.library):
                # The worker renames the library into place before it removes the lock: look again.
                valid = worker.library_is_valid(self.library)
                if not valid:
                    self._fail("the build left no valid library")
            if valid:
                self._state = "ready"
                if self.compile_time_s:
                    log.info("%s compiled in %.1f s (%s)", self.name, self.compile_time_s, self.library)
        return self._state

    def wait(self, timeout_s: float | None) -> str:
        """Block until the build is no longer pending (or ``timeout_s`` passed); the status."""
        deadline = None if timeout_s is None else time.monotonic() + timeout_s
        while self.status() == "pending":
            left = None if deadline is None else deadline - time.monotonic()
            if left is not None and left <= 0:
                break
            proc = self._process
            if proc is None:
                time.sleep(_POLL_S if left is None else min(_POLL_S, left))
                self._next_check_s = 0.0
                continue
            try:
                proc.wait(timeout=left)
            except subprocess.TimeoutExpired:
                pass
        return self._state

    def _fail(self, reason: str) -> None:
        log.warning("compiling %s failed (%s); keeping %s", self.name, reason, self.fallback)
        self._state = "failed"


_BUILDS: dict[Path, _Build] = {}
_BUILDS_LOCK = threading.Lock()


def _compiler() -> str:
    return os.environ.get("CC", "gcc")


def _build_for(name: str, source: bytes, suffix: str, fallback: str = "the interpreted function") -> _Build:
    """This process's build of the library for ``source`` (started on first request); ``fallback``
    names what answers if it fails (for the warning)."""
    lib = _library(name, source)
    with _BUILDS_LOCK:
        build = _BUILDS.get(lib)
        if build is None or (build.status() == "ready" and not worker.library_is_valid(lib)):
            build = _BUILDS[lib] = _Build(name, lib, source, suffix, fallback)
        return build


class CompiledLater:
    """A CasADi function usable at once (interpreted) that becomes compiled C when its library is ready.

    Creating one costs only hashing ``source``; if the cache does not
    hold a valid library, the compiler starts in a detached, low-priority
    process (unless this process or another one is already building it).
    :attr:`function` is the compiled function once the library is valid and
    loaded, the interpreted one until then, or for good if the compile failed or
    the loaded library does not reproduce the interpreted function on a probe
    input. Callers that hold per-function state (buffers) read :attr:`function`
    at a point of their choosing and swap there.

    Args:
        interpreted: The function (or Ipopt solver) as built in Python.
        source: What the library is built from: C, or ``interpreted`` serialized (the worker then
            generates the C); its hash names the library.
        suffix: ``".c"`` or ``".casadi"``, what ``source`` is.
        load: Turns a valid library into the compiled function (a CasADi ``external``, or any
            callable built from the library, e.g. a ``ctypes`` entry point).
        probe: Check the loaded function against ``interpreted`` on a fixed input (functions, not solvers).
        name: Name of the library (default: ``interpreted``'s).
        fallback: What answers while (or if) the library is not loaded, for warnings.
    """

    def __init__(self, interpreted: ca.Function, source: bytes, suffix: str,
                 load: Callable[[Path], Any], probe: bool = True, name: str | None = None,
                 fallback: str = "the interpreted function") -> None:
        self.interpreted = interpreted
        self._load, self._probe = load, probe
        self._compiled: Any = None
        self._unusable = False
        self._lock = threading.Lock()
        self.build = _build_for(name or interpreted.name(), source, suffix, fallback)
        self.library = self.build.library

    @property
    def function(self) -> Any:
        """The compiled function if its library is loaded, else the interpreted one."""
        if self._compiled is None and not self._unusable and self.build.status() == "ready":
            with self._lock:
                if self._compiled is None and not self._unusable:
                    self._compiled = self._try_load()
                    self._unusable = self._compiled is None
        return self._compiled if self._compiled is not None else self.interpreted

    @property
    def is_compiled(self) -> bool:
        """:attr:`function` is the compiled one (after taking in a finished build)."""
        return self.function is not self.interpreted

    def wait(self, timeout_s: float | None = None) -> bool:
        """Block until the build is done (at most ``timeout_s``); True if :attr:`function` is compiled."""
        self.build.wait(timeout_s)
        return self.is_compiled

    def _try_load(self) -> Any:
        try:
            fn = self._load(self.library)
            if self._probe and not _probe_matches(fn, self.interpreted):
                raise RuntimeError("its outputs differ from the interpreted function's")
        except RuntimeError as exc:
            log.warning("not using %s (%s); keeping %s", self.library, exc, self.build.fallback)
            return None
        log.debug("loaded %s", self.library)
        return fn


def background_function(fn: ca.Function) -> CompiledLater:
    """``fn`` now, compiled C (an ``external``) once its library is built (see :class:`CompiledLater`)."""
    return CompiledLater(fn, fn.serialize().encode(), ".casadi", lambda lib: ca.external(fn.name(), str(lib)))


def background_nlpsol(solver: ca.Function, options: dict[str, Any]) -> CompiledLater:
    """The Ipopt ``solver`` now, the same solver on compiled functions once built (see :class:`CompiledLater`)."""
    with tempfile.TemporaryDirectory() as tmp:
        source = _nlpsol_source(solver, Path(tmp)).read_bytes()
    return CompiledLater(solver, source, ".c",
                         lambda lib: ca.nlpsol(solver.name() + "_compiled", "ipopt", str(lib), options), probe=False)


def compiled_function(fn: ca.Function) -> ca.Function:
    """``fn`` as compiled C (an ``external``), or ``fn`` itself if compiling fails; waits for the compile."""
    later = background_function(fn)
    later.wait()
    return later.function


def compiled_nlpsol(solver: ca.Function, options: dict[str, Any]) -> ca.Function:
    """An Ipopt solver equivalent to ``solver`` whose functions are compiled C, or ``solver`` if that fails.

    Waits for the compile; :func:`background_nlpsol` does not.
    """
    later = background_nlpsol(solver, options)
    later.wait()
    return later.function


class BufferedLater:
    """A CasADi function called through preallocated buffers, compiled in the background after a few calls.

    For small functions called often from Python (a call with numpy arrays costs a few
    microseconds instead of the tens a ``DM`` call takes). After ``compile_after`` calls the
    function is handed to :func:`background_function`; the compiled one is swapped in at the
    first call after its library is ready. ``compile_after=None`` never compiles.

    Args:
        fn: The function. Inputs may be flat (column-major) or matrices; :meth:`__call__`
            returns the flat output buffers, :attr:`shaped` views of them in each output's shape.
        compile_after: Calls before the background compile starts.
    """

    def __init__(self, fn: ca.Function, compile_after: int | None = 5) -> None:
        self.interpreted = fn
        self._compile_after, self._calls = compile_after, 0
        self._later: CompiledLater | None = None
        self._bind(fn)

    def _bind(self, fn: ca.Function) -> None:
        self.function = fn
        self.args = [np.zeros(fn.nnz_in(i)) for i in range(fn.n_in())]
        self.outs = [np.zeros(fn.nnz_out(j)) for j in range(fn.n_out())]
        self.shaped = [r.reshape(fn.size_out(j), order="F") for j, r in enumerate(self.outs)]
        self._buffer, self._trigger = fn.buffer()
        for i, a in enumerate(self.args):
            self._buffer.set_arg(i, memoryview(a))  # type: ignore[call-arg, arg-type]
        for j, r in enumerate(self.outs):
            self._buffer.set_res(j, memoryview(r))  # type: ignore[call-arg, arg-type]

    @property
    def is_compiled(self) -> bool:
        """The compiled function is in use."""
        return self.function is not self.interpreted

    def compile(self, wait: bool = True) -> bool:
        """Start the background compile now (if not started); with ``wait``, block until it is done.

        Returns True if the compiled function is in use (never with ``compile_after=None``).
        """
        if self._compile_after is None:
            return False
        if self._later is None:
            self._later = background_function(self.interpreted)
        if wait:
            self._later.wait()
        if self._later.function is not self.function:
            self._bind(self._later.function)
        return self.is_compiled

    def __call__(self, *args: np.ndarray) -> list[np.ndarray]:
        """Evaluate; returns the flat output buffers (valid until the next call: copy what you keep)."""
        self._calls += 1
        if self._compile_after is not None and self._later is None and self._calls >= self._compile_after:
            self._later = background_function(self.interpreted)
        if self._later is not None and self._later.function is not self.function:
            self._bind(self._later.function)
        for buf, value in zip(self.args, args):
            buf[:] = value.ravel(order="F") if np.ndim(value) == 2 else value  # a view for F-ordered arrays
        self._trigger()
        return self.outs
