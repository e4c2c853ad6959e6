"""Build hook: compile quadctl's numba kernels while building, so an install's first run does not.

The project's metadata is in pyproject.toml. Building a wheel (``pip install .``) runs the bundled
default study once against the freshly built package; numba caches the kernels it compiles inside the
package (``quadctl/_kernels``, see ``quadctl/_numba.py``) and the wheel carries them (the MPC's active-set
solve is compiled too, on a two-variable problem: the types are the MPC's). They are keyed by
the content of every kernel source together and this machine's CPU: a wheel moved to another machine recompiles. An
editable install, ``QUADCTL_NO_PRECOMPILE=1`` or a failure here skips it (the first run then compiles,
saying so on stderr).
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile

from setuptools import setup
from setuptools.command.build_py import build_py

# The default study's report, and the MPC's active-set solve (no study of the default kind calls it).
_WARM = (
    "import numpy as np, quadctl\n"
    "quadctl.load_study().report()\n"
    "from quadctl.controllers.active_set import ActiveSet, KKTSystem, solve_on_active_set as solve\n"
    "solve(KKTSystem.build(np.eye(2), np.eye(2)), np.ones(2), -np.ones(2), np.ones(2), ActiveSet.empty())\n"
)


class BuildWithKernels(build_py):
    def run(self) -> None:
        super().run()
        if getattr(self, "editable_mode", False) or os.environ.get("QUADCTL_NO_PRECOMPILE"):
            return
        env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
        # The built package first, then what pip put on PYTHONPATH: its isolated build environment (the build
        # requirements) reaches this interpreter through it, not through the interpreter's own site-packages.
        inherited = [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p]
        env["PYTHONPATH"] = os.pathsep.join([os.path.abspath(self.build_lib), *inherited])
        print("compiling quadctl's numba kernels into the build (about a minute, once per install)", file=sys.stderr)
        try:
            with tempfile.TemporaryDirectory() as cwd:
                subprocess.run([sys.executable, "-c", _WARM], env=env, cwd=cwd, check=True, timeout=1800)
        except (OSError, subprocess.SubprocessError) as exc:
            print(f"warning: quadctl's kernels were not compiled ahead ({exc}); its first run compiles them",
                  file=sys.stderr)  # fmt: skip


setup(cmdclass={"build_py": BuildWithKernels})
