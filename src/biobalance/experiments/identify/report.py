"""The identification's outputs: the deviation file, report.md, the overlay figure, residuals."""

from __future__ import annotations

import io
from pathlib import Path

from biobalance.config.params import JOINTS
from biobalance.experiments.identify.deviation import PRIORS, deviation_toml
from biobalance.experiments.identify.fit import FLOOR_RATIO, Identification
from biobalance.io.atomic import atomic_write
from biobalance.report.figures import pyplot

__all__ = ["write_outputs"]


def _overlay_png(res: Identification) -> bytes:
    plt = pyplot()
    n = len(res.t_s)
    fig, axes = plt.subplots(3, n, figsize=(9 * n, 7), sharex="col", squeeze=False)
    for k in range(n):
        for j, name in enumerate(JOINTS):
            ax = axes[j, k]
            t = res.t_s[k]
            ax.plot(t, res.measured_deg[k][:, j], "k", lw=0.8, label="measured")
            ax.plot(t, res.nominal_deg[k][:, j], "tab:blue", lw=0.6, alpha=0.7, label="nominal")
            ax.plot(t, res.fitted_deg[k][:, j], "tab:red", lw=0.8, label="identified")
            ax.set_ylabel(f"{name} [deg]")
        axes[0, k].legend(loc="upper right")
        axes[-1, k].set_xlabel("t [s]")
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100)
    plt.close(fig)
    return buf.getvalue()


def write_outputs(res: Identification, out: Path, logs: list[Path]) -> list[Path]:
    """Write ``out`` (the deviation file) and, beside it, ``<stem>_report.md``,
    ``<stem>_overlay.png`` and ``<stem>_residuals.csv``; all built first, then written whole.

    Parameters
    ----------
    res : Identification
        The fit.
    out : Path
        The deviation file (TOML) to write.
    logs : list of Path
        The run folders fitted (named in the report).

    Returns
    -------
    list of Path
        The files written.
    """
    not_id = [e.name for e in res.estimates if not e.identifiable]
    header = (
        "biobalance identify: the robot's deviations from its model, identifiable ones only\n"
        f"from {', '.join(str(p) for p in logs)}; rms {res.rms_deg:.3f} deg "
        f"(nominal {res.rms_nominal_deg:.3f}, noise floor {res.noise_floor_deg:.3f})\n"
        + (f"not identifiable (left nominal): {', '.join(not_id)}\n" if not_id else "")
        + "use: biobalance emulate --physical THIS_FILE ..."
    )
    toml = deviation_toml({e.name: e.value for e in res.estimates if e.identifiable}, header)
    lines = [
        "# Identification report",
        "",
        f"Logs: {', '.join(f'`{p}`' for p in logs)}. Residual rms {res.rms_deg:.3f} deg after "
        f"the fit, {res.rms_nominal_deg:.3f} deg with the nominal model, against a noise "
        f"floor of {res.noise_floor_deg:.3f} deg (the potentiometers' rounding and the logs' "
        f"own white noise: what a perfect model would leave; a fit above {FLOOR_RATIO:g} x it "
        "is refused); "
        f"{res.evaluations} replays. Servo frame phase per log: "
        f"{', '.join(f'{1e3 * ph:.0f} ms' for ph in res.latch_phase_s)}.",
        "",
        "| parameter | estimate | 95 % half-width | naive half-width | prior | identifiable |",
        "|---|---|---|---|---|---|",
    ]
    for e in res.estimates:
        pr = PRIORS[e.name]
        lines.append(
            f"| {e.name} | {e.value:.4g} {pr.unit} | {e.half_width_95:.3g} | "
            f"{e.naive_half_width_95:.3g} | {pr.nominal:g} +- {pr.half_range:g} | "
            f"{'yes' if e.identifiable else 'no'} |"
        )
    lines += [
        "",
        "Intervals: the Newey-West (HAC) sandwich (J^T J)^-1 B (J^T J)^-1, Bartlett weights, "
        f"bandwidth {res.hac_lag} samples (twice the lag where the residuals' autocorrelation "
        "dies out): the "
        f"{res.residuals} residuals are worth about {res.effective_samples:.0f} independent "
        "ones; plus the potentiometers' rounding, one error per stretch in which a joint "
        "moves less than a count (a held posture: one error for the whole hold, which no "
        "autocorrelation window sees). 'naive' is s^2 (J^T J)^-1, which assumes independent "
        "residuals (shown for comparison only). A parameter whose 95 % interval is wider "
        "than its prior range is not identifiable from these logs and is left out of the "
        "deviation file.",
        "",
        f"![measured vs simulated]({out.stem}_overlay.png)",
        "",
    ]
    rows = []
    for k in range(len(res.t_s)):
        r = res.fitted_deg[k] - res.measured_deg[k]
        rows += [
            f"{k},{t:.6f}," + ",".join(f"{v:.5f}" for v in rr)
            for t, rr in zip(res.t_s[k], r, strict=True)
        ]
    csv = "log,t,res_ankle_deg,res_knee_deg,res_hip_deg\n" + "\n".join(rows) + "\n"
    files = {
        out: toml,
        out.with_name(f"{out.stem}_report.md"): "\n".join(lines),
        out.with_name(f"{out.stem}_overlay.png"): _overlay_png(res),
        out.with_name(f"{out.stem}_residuals.csv"): csv,
    }
    for path, data in files.items():
        atomic_write(path, data)
    return list(files)
