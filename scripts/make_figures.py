"""Regenerate the figures the README shows (from the bundled default study).

Run: ``python scripts/make_figures.py`` (writes docs/figures/poles.png and docs/figures/step_x.png).
"""

from __future__ import annotations

from pathlib import Path

import quadctl
from quadctl.plots import pole_map, step_figures

OUT = Path(__file__).resolve().parents[1] / "docs" / "figures"


def main() -> None:
    OUT.mkdir(parents=True, exist_ok=True)
    report = quadctl.load_study().report()
    pole_map(report, OUT / "poles.png")
    for name, fig in step_figures(report):
        if name.endswith("_x"):
            fig.tight_layout()
            fig.savefig(OUT / "step_x.png", dpi=90)
        import matplotlib.pyplot as plt

        plt.close(fig)
    print(f"wrote {OUT / 'poles.png'} and {OUT / 'step_x.png'}")


if __name__ == "__main__":
    main()
