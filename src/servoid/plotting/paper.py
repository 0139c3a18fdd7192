"""Figures of the paper's Section 6 study (Figs 2-4) and of Table 1."""

from __future__ import annotations

import numpy as np

from ..estimators.registry import display_label
from .figures import save_figure, subplots

__all__ = ["figure_estimates", "figure_omega1", "figure_eigenvalues", "figure_emps", "figure_accuracy"]

_STYLE = {"batch-ls": ("LS (off-line)", "tab:gray"), "rls": ("RLS", "tab:orange"),
          "rmc": ("RMC (reconstruction)", "tab:green"), "proposed": ("Proposed", "tab:blue"),
          "gradient": ("Gradient", "tab:purple"), "normalized-gradient": ("Normalised gradient", "tab:brown")}


def figure_estimates(job, methods, path, title: str):
    """Fig. 2: estimate trajectories of each method, nominal values dashed."""
    p = len(job.parameters)
    fig, axes = subplots((p + 1) // 2, 2, figsize=(10.5, 2.6 * ((p + 1) // 2)), squeeze=False, sharex=True)
    for i, name in enumerate(job.parameters):
        ax = axes.flat[i]
        lo, hi = job.truth[i] - abs(job.truth[i]), job.truth[i] + abs(job.truth[i])
        for m in methods:
            r = job.methods[m]
            label, colour = _STYLE.get(m, (m, None))
            ax.plot(r.t, np.clip(r.trajectory[:, i], lo - abs(job.truth[i]), hi + abs(job.truth[i])), lw=1.1,
                    label=display_label(m, label), color=colour)
        ax.axhline(job.truth[i], color="k", ls="--", lw=0.9, label="nominal")
        ax.set_ylim(lo, hi)
        ax.set_ylabel(name)
        ax.grid(alpha=0.3)
    for ax in axes.flat[p:]:
        ax.set_visible(False)
    axes.flat[0].legend(fontsize=7, loc="best")
    for ax in axes[-1]:
        ax.set_xlabel("t [s]")
    fig.suptitle(title + " (axes clipped to 0..2x nominal)")
    fig.tight_layout()
    save_figure(fig, path)


def figure_omega1(job, path, title: str):
    """Fig. 3: |theta_tilde^T phi2| against the region bound S(t) (62)."""
    r = job.methods["proposed"]
    fig, ax = subplots(figsize=(8, 3.2))
    ax.semilogy(r.t, r.series["S"], color="tab:blue", lw=1.0, label="S(t) (62)")
    ax.semilogy(r.t, r.series["theta_tilde_phi2"], "--", color="tab:red", lw=1.0, label="|theta_tilde^T phi2|")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("acceleration [rad/s^2]")        # theta^T phi is the model's acceleration
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    ax.set_title(title)
    fig.tight_layout()
    save_figure(fig, path)


def figure_eigenvalues(job, path, title: str):
    """Fig. 4: lambda_min(P^-1) and lambda_min(R) over time."""
    r = job.methods["proposed"]
    fig, ax = subplots(figsize=(8, 3.2))
    ax.semilogy(r.t, r.series["info_min"], lw=1.1, label="lambda_min(P^-1)")
    ax.semilogy(r.t, np.where(r.series["R_min"] > 0, r.series["R_min"], np.nan), lw=1.1, label="lambda_min(R) (where > 0)")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("smallest eigenvalue")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    ax.set_title(title)
    fig.tight_layout()
    save_figure(fig, path)


def figure_emps(study, path):
    """Convergence of the physical parameters on EMPS: deviation from IDIM-LS (%)."""
    ref = np.array([study.reference[n] for n in study.names])
    fig, axes = subplots(2, 2, figsize=(10.5, 5.4), sharex=True)
    for i, (ax, name) in enumerate(zip(axes.flat, study.names)):
        for m, (t, phys) in study.physical_history.items():
            dev = 100.0 * np.abs(phys[:, i] - ref[i]) / abs(ref[i])
            ax.semilogy(t, np.maximum(dev, 1e-3), lw=1.0, label=display_label(m, study.results[m].label))
        ax.axhline(1.0, color="k", ls=":", lw=0.8)
        ax.set_ylim(1e-2, 1e3)
        ax.set_ylabel(f"|{name} - IDIM-LS| (%)")
        ax.grid(alpha=0.3, which="both")
    axes.flat[0].legend(fontsize=7)
    for ax in axes[-1]:
        ax.set_xlabel("t [s]")
    fig.suptitle("EMPS: on-line estimates against the IDIM-LS reference (1 % dotted)")
    fig.tight_layout()
    save_figure(fig, path)


def figure_accuracy(rows, path):
    """Worst final error against encoder resolution, one line per method and differentiator."""
    lines = {}
    for ppr, label, dlabel, final, rms, band in rows:
        lines.setdefault((label, dlabel), {}).setdefault(ppr, []).append(float(np.max(np.abs(final))))
    order = [0, 10000, 2000, 500]
    fig, ax = subplots(figsize=(8.5, 5.2))
    for (label, dlabel), byppr in lines.items():
        xs = [i for i, p in enumerate(order) if p in byppr]
        ys = [np.mean(byppr[order[i]]) for i in xs]
        ax.semilogy(xs, ys, marker="o", lw=1.0, label=label if dlabel == "-" else f"{label} / {dlabel}")
    ax.set_xticks(range(len(order)), ["ideal", "10000", "2000", "500"])
    ax.set_xlabel("encoder pulses per revolution")
    ax.set_ylabel("worst |final error| (%)")
    ax.axhline(0.5, color="k", ls=":", lw=0.8)
    ax.grid(alpha=0.3, which="both")
    # below the axes, not on them: eight entries "best" placed inside hid the lowest lines (RLS at 0.3 %)
    ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.16), ncol=2, frameon=False)
    ax.set_title("Accuracy study (servo benchmark, 50 % off; 0.5 % dotted)")
    fig.tight_layout()
    save_figure(fig, path)
