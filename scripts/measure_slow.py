"""Rewrite tests/slow.txt from a whole-suite run's durations: ``pytest --durations=0 > LOG``, then
``python scripts/measure_slow.py LOG --commit SHA``.

A test is listed when its setup and call took 2 s or more together. Notebooks are not listed (the root
conftest.py marks every notebook slow), and neither is a test marked slow in its own file.
"""

from __future__ import annotations

import argparse
import collections
import datetime
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SLOW_S = 2.0
_LINE = re.compile(r"^\s*([\d.]+)s (setup|call|teardown)\s+(.+?)\s*$")


def durations(log: str) -> dict[str, float]:
    """Setup plus call time [s] of each test in a ``--durations=0`` report."""
    out: collections.Counter[str] = collections.Counter()
    for line in log.splitlines():
        m = _LINE.match(line)
        if m and m.group(2) != "teardown":
            out[m.group(3)] += float(m.group(1))
    return dict(out)


def marked_in_file(node: str) -> bool:
    """Whether the test's own file marks it slow (the decorator right above its ``def``)."""
    path, _, name = node.partition("::")
    func = name.split("[", 1)[0]
    source = (ROOT / path).read_text(encoding="utf-8").splitlines()
    for i, line in enumerate(source):
        if re.match(rf"def {re.escape(func)}\(", line):
            above = source[max(0, i - 4) : i]
            return any("pytest.mark.slow" in a for a in above)
    return False


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("log")
    parser.add_argument("--commit", required=True)
    args = parser.parse_args()
    times = durations(Path(args.log).read_text(encoding="utf-8"))
    # An id that embeds the checkout's absolute path names the test only in that checkout.
    for node in [n for n in times if "[/" in n]:
        print(f"not listed, its id holds an absolute path (give the parametrisation ids): {node}")
        del times[node]
    slow = sorted(
        ((t, n) for n, t in times.items() if t >= SLOW_S and ".ipynb" not in n and not marked_in_file(n)),
        reverse=True,
    )
    today = datetime.date.today().isoformat()
    head = [
        "# Tests marked slow by measurement (the root conftest.py reads this file): setup and call took 2 s or",
        f"# more together in `pytest --durations=0` at {args.commit}, {today} on the 2-core machine (a fresh clone).",
        "# A test marked in its own file (@pytest.mark.slow) is not listed, nor are the notebooks (all slow).",
        "# Re-measure with scripts/measure_slow.py when a test's time moves.",
        "# seconds  node id",
    ]
    rows = [f"{t:<8.2f} {n}" for t, n in slow]
    (ROOT / "tests" / "slow.txt").write_text("\n".join(head + rows) + "\n", encoding="utf-8")
    print(f"{len(rows)} tests listed")


if __name__ == "__main__":
    main()
