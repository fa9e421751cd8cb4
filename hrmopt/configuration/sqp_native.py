"""The SQP iteration of :mod:`hrmopt.configuration.sqp` as compiled C (``sqp_driver.c``).

One SQP iteration in Python costs 4-6x what it costs in C (``benchmarks/sqp_breakdown.py``),
most of it the overhead of some thirty small numpy and CasADi calls. The driver does the
same iteration in C: it is appended to the C that CasADi generates for the SQP's two
functions (``(x, p, lam) -> (f, grad f, g, J, H)`` and ``(x, p) -> (f, g)``), compiled once per
NLP in a detached process (:mod:`hrmopt.codegen`, cached on disk) and loaded as a CasADi
``external``. Its QP solver is a dense dual active-set method (Goldfarb and Idnani), exact on
these small, strictly convex QPs (the SQP's Hessian is convexified with an eigenvalue floor).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import numpy as np

from ..codegen import BufferedLater, CompiledLater

#: The C source of the driver (appended to the generated functions).
DRIVER_SOURCE = Path(__file__).with_name("sqp_driver.c")
#: Status codes of the driver's ``info[2]``.
STATUS = {0: "converged", 1: "iteration limit", 2: "QP not solved", 3: "line search failed"}


@dataclass(frozen=True)
class NativeOutcome:
    """What the driver returns: the last iterate, multipliers, and how it ended."""

    x: np.ndarray
    lam_g: np.ndarray
    converged: bool
    iterations: int
    status: str


class NativeSqp:
    """The compiled driver for one NLP, built in the background; :attr:`ready` once loaded.

    Args:
        name: Name of the driver (a C identifier).
        eval_fn: ``(x, p, lam) -> (f, grad f, g, J, H)``, dense outputs.
        merit_fn: ``(x, p) -> (f, g)``, dense outputs.
        n_eq: Leading equality rows of ``g``.
    """

    def __init__(self, name: str, eval_fn: ca.Function, merit_fn: ca.Function, n_eq: int) -> None:
        n, n_p, n_g = eval_fn.nnz_in(0), eval_fn.nnz_in(1), eval_fn.nnz_out(2)
        self.name = f"{name}_driver"
        gen = ca.CodeGenerator(f"{self.name}.c", {"with_header": False})
        gen.add(eval_fn)
        gen.add(merit_fn)
        sizes = {"SZ_ARG": max(eval_fn.sz_arg(), merit_fn.sz_arg()), "SZ_RES": max(eval_fn.sz_res(), merit_fn.sz_res()),
                 "SZ_IW": max(eval_fn.sz_iw(), merit_fn.sz_iw()), "SZ_W": max(eval_fn.sz_w(), merit_fn.sz_w())}
        defines = {"N": n, "NP": n_p, "NG": n_g, "NEQ": n_eq, "EVAL": eval_fn.name(), "MERIT": merit_fn.name(),
                   "DRIVER": self.name, **sizes}
        header = "".join(f"#define SQP_{key} {value}\n" for key, value in defines.items())
        source = gen.dump() + "\n" + header + DRIVER_SOURCE.read_text()
        self._later = CompiledLater(eval_fn, source.encode(), ".c", lambda lib: ca.external(self.name, str(lib)),
                                    probe=False, name=self.name)
        self._call: BufferedLater | None = None  # the loaded driver, called through buffers

    @property
    def ready(self) -> bool:
        """True once the compiled driver is loaded."""
        return self._later.is_compiled

    def wait(self, timeout_s: float | None = None) -> bool:
        """Block until the build is done (at most ``timeout_s``); True if the driver is ready."""
        return self._later.wait(timeout_s)

    def solve(self, x0: np.ndarray, p: np.ndarray, lbx: np.ndarray, ubx: np.ndarray, lbg: np.ndarray,
              ubg: np.ndarray, lam0: np.ndarray, settings: np.ndarray) -> NativeOutcome:
        """Run the driver (only when :attr:`ready`); ``settings`` as in ``sqp_driver.c``."""
        if self._call is None:
            self._call = BufferedLater(self._later.function, compile_after=None)  # already compiled
        x, lam, info = self._call(x0, p, lbx, ubx, lbg, ubg, lam0, settings)
        return NativeOutcome(x.copy(), lam.copy(), bool(info[0] > 0.5), int(info[1]), STATUS.get(int(info[2]), "unknown"))
