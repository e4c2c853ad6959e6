"""Compile quadctl's numba kernels ahead of their first use: ``python -m quadctl._warm``.

The build of a wheel runs it (``setup.py``) and so does the test suite before its workers start (the root
``conftest.py``): each xdist worker would otherwise compile the same kernels at the same time, and each
subprocess a test starts before they were cached would compile them again.

Three processes compile at once: the analysis kernels (the loop summaries of the default study and of the
stock Crazyflie study, and the MPC's active-set solve, which no study of the default kind calls); the flight
of the linear laws (``fly``), then the default report (the orbit and metrics kernels) and a sweep's
reductions of a batch; and the flight of the flight stacks' cascades (``fly_stack``). From an empty cache
here on 2026-12-21 the three took 63 s (numba's compile events in an earlier run of two processes on the two
cores: about 40 s of analysis, 39 s of ``fly`` and 10 s after it, and 33 s of ``fly_stack``).

Once every part succeeds, a marker named by the kernel sources' digest and this CPU is left in the cache folder:
a later call finds it and returns at once. Where the marker is missing but an installed quadctl (a wheel, whose
build ran this) has it, the installed kernels are those of the same sources on this CPU: they are copied
instead of compiled (CI installs the wheel, then tests the checkout). Kernels the parts do not reach still
compile where first used.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import sys

__all__ = ["main", "marker"]

_PARTS = ("analysis", "flight", "stacks")
#: The stock Crazyflie study: a flight stack's cascade, every parameter at its firmware default.
_CRAZYFLIE = {"vehicle": "crazyflie", "controller": {"type": "crazyflie"}, "steps": []}


def marker() -> str:
    """The path of the marker that says this machine's cache holds the current kernels (module docstring)."""
    import llvmlite.binding as llvm

    from quadctl._numba import _PACKAGE, _kernel_sources_digest

    folder = os.environ.get("NUMBA_CACHE_DIR") or os.path.join(_PACKAGE, "_kernels")
    features = hashlib.sha256(llvm.get_host_cpu_features().flatten().encode()).hexdigest()[:8]
    cpu = f"{llvm.get_host_cpu_name()}-{features}"
    return os.path.join(folder, f"warm-{_kernel_sources_digest()[:16]}-{cpu}")


def _installed_kernels() -> list[str]:
    """The ``_kernels`` folders of every installed distribution of quadctl on the path (a checkout built in
    place lists its own ``quadctl.egg-info`` too; an editable install's folder need not exist)."""
    from importlib import metadata

    found = (os.path.abspath(str(d.locate_file("quadctl/_kernels"))) for d in metadata.distributions(name="quadctl"))
    return list(dict.fromkeys(found))


def _adopt(done: str) -> bool:
    """Copy an installed package's kernels where ``done`` (:func:`marker`) says they belong, if that package
    holds the same marker; False when none does (module docstring)."""
    here = os.path.abspath(os.path.dirname(done))
    for there in _installed_kernels():
        if there != here and os.path.exists(os.path.join(there, os.path.basename(done))):
            shutil.copytree(there, here, dirs_exist_ok=True)
            print(f"quadctl's numba kernels: the installed package's, compiled for these sources on this CPU ({there})",
                  file=sys.stderr)  # fmt: skip
            return True
    return False


def _analysis() -> None:
    import numpy as np

    import quadctl
    from quadctl.analysis.summary import loop_summary
    from quadctl.controllers.active_set import ActiveSet, KKTSystem, solve_on_active_set

    for study in (quadctl.load_study(), quadctl.load_study(_CRAZYFLIE)):
        loop_summary(study.setup)
    solve_on_active_set(KKTSystem.build(np.eye(2), np.eye(2)), np.ones(2), -np.ones(2), np.ones(2), ActiveSet.empty())


def _flight() -> None:
    import numpy as np

    import quadctl
    from quadctl.sim import simulate, simulate_batch

    study = quadctl.load_study()
    study.simulate(duration=0.1)
    s = study.setup
    # The loop that calls a law's Python step (a law without a compiled form, or ``compiled: false``).
    python_stepped = s.options.model_copy(update={"compiled": False})
    simulate(s.flown_plant, study.controller, s.initial_state, 0.05, python_stepped)
    study.report()  # the kernels after the flight (orbit, metrics); the analysis ones are cached by then
    batch = simulate_batch(s.plant, study.controller, np.stack([s.initial_state] * 2), 0.05, s.options)
    batch.peaks(), batch.axis(2, 0.0)  # a sweep's reductions of each batch


def _stacks() -> None:
    import quadctl

    quadctl.load_study(_CRAZYFLIE).simulate(duration=0.05)


def main(argv: list[str]) -> int:
    """Compile the kernels (``argv`` empty: every part at once, unless the marker exists) or one part."""
    if argv:
        {"analysis": _analysis, "flight": _flight, "stacks": _stacks}[argv[0]]()
        return 0
    done = marker()
    if os.path.exists(done) or _adopt(done):
        return 0
    print("compiling quadctl's numba kernels (about a minute, once per checkout or install)", file=sys.stderr)
    procs = [subprocess.Popen([sys.executable, "-m", "quadctl._warm", part]) for part in _PARTS]
    codes = [p.wait() for p in procs]
    if any(codes):
        return 1
    os.makedirs(os.path.dirname(done), exist_ok=True)
    with open(done, "w", encoding="utf-8"):
        pass
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
