"""Build hook: compile quadctl's numba kernels while building, so an install's first run does not.

The project's metadata is in pyproject.toml. Building a wheel (``pip install .``) runs the bundled
compiler on the freshly built package (``python -m quadctl._warm``: the default study's analysis and flight,
and the MPC's active-set solve); numba caches the kernels inside the package (``quadctl/_kernels``, see
``quadctl/_numba.py``) and the wheel carries them. They are keyed by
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
        try:
            with tempfile.TemporaryDirectory() as cwd:
                warm = [sys.executable, "-m", "quadctl._warm"]
                subprocess.run(warm, env=env, cwd=cwd, check=True, timeout=1800)
        except (OSError, subprocess.SubprocessError) as exc:
            print(f"warning: quadctl's kernels were not compiled ahead ({exc}); its first run compiles them",
                  file=sys.stderr)  # fmt: skip


setup(cmdclass={"build_py": BuildWithKernels})
