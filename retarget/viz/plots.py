"""Figures with matplotlib (Agg backend, headless): the paper's Fig. 4-style tracking plot, and
:func:`fixed_layout`, the margins the project's figures are laid out with."""

from __future__ import annotations

import os
import textwrap
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from retarget.execution.pid import ExecutionResult


def fixed_layout(fig, *, left: float = 0.85, right: float = 0.22, top: float = 0.45, bottom: float = 0.6,
                 hgap: float = 0.4, wgap: float = 0.7) -> None:  # noqa: ANN001 - a matplotlib Figure
    """Place ``fig``'s grid of axes with these margins and gaps, in inches.

    What ``tight_layout`` finds for these figures (tick labels of a few characters, one-line titles
    and axis labels; measured on the demo's figures and given some slack), without drawing every
    text first to measure it: that drawing was about half the cost of writing each figure.
    """
    width, height = fig.get_size_inches()
    gs = next((ax.get_subplotspec().get_gridspec() for ax in fig.axes if ax.get_subplotspec() is not None), None)
    rows, cols = (1, 1) if gs is None else gs.get_geometry()
    tall = (height - top - bottom - (rows - 1) * hgap) / rows  # one axes, inches
    wide = (width - left - right - (cols - 1) * wgap) / cols
    if tall <= 0.2 or wide <= 0.2:  # a figure too small for these margins: let matplotlib fit it
        fig.tight_layout()
        return
    fig.subplots_adjust(left=left / width, right=1 - right / width, bottom=bottom / height, top=1 - top / height,
                        hspace=hgap / tall if rows > 1 else 0.2, wspace=wgap / wide if cols > 1 else 0.2)


def plot_tracking(result: "ExecutionResult", path: str | os.PathLike[str], *,
                  joints: Sequence[str] | None = None, title: str = "") -> Path:
    """Per joint, the target and the executed angle (degrees) over the targets, plus E_t and mean |error|.

    Like the paper's Fig. 4 ("measured" = target, "estimated" = executed), one
    panel per joint (default: the observed joints), and a last panel with E_t (the paper's
    signed mean over the joints) and the mean |error| per target. Written as PNG; returns the path.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = tuple(joints) if joints is not None else result.observed_joints
    cols = [result.joint_names.index(j) for j in names]
    report = result.report(names)
    k = np.arange(result.targets.shape[0])
    fig, axes = plt.subplots(len(cols) + 1, 1, figsize=(8, 1.6 * (len(cols) + 1)), sharex=True)
    for ax, j, name in zip(axes, cols, names):
        ax.plot(k, np.degrees(result.targets[:, j]), label="target", color="tab:blue")
        ax.plot(k, np.degrees(result.achieved[:, j]), label="executed", color="tab:orange", linestyle="--")
        ax.set_ylabel(f"{name}\n[deg]", fontsize=8)
        ax.tick_params(labelsize=7)
    axes[0].legend(fontsize=7, loc="upper right")
    axes[-1].plot(k, report.e_t_signed_deg, color="tab:purple", label="E_t (paper Eq., signed)")
    axes[-1].plot(k, report.e_t_deg, color="tab:red", label="mean |error|")
    axes[-1].legend(fontsize=7, loc="upper right")
    axes[-1].set_ylabel("error [deg]", fontsize=8)
    axes[-1].set_xlabel("target index t")
    axes[-1].tick_params(labelsize=7)
    heading = textwrap.wrap(title or f"E_t {report.eq_mean_deg:+.2f} ± {report.eq_std_deg:.2f} deg, "
                                     f"mean |error| {report.mean_deg:.2f} ± {report.std_deg:.2f} deg", 100)
    fig.suptitle("\n".join(heading), fontsize=9)  # wrapped: a long title would run off the page
    fixed_layout(fig, left=0.9, right=0.22, top=0.32 + 0.17 * len(heading), bottom=0.6, hgap=0.22)
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=100)
    plt.close(fig)
    return out
