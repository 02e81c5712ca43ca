"""Per-athlete PDF report (matplotlib, A4 landscape pages): cover with data-quality table, take-off kinematics,
GRF normal to / along the table in body weights (each jump + mean ± SD), aerodynamic drag and lift (total and
per part), joint moments (N·m/kg), muscle activations and torque contributions of the study's groups, and a
table of peak values and take-off speed. Time axis: time to release (s; 0 = release from the table)."""
from __future__ import annotations

import textwrap
from functools import partial
from pathlib import Path

import numpy as np

from takeoff.fileio import atomic_path
from takeoff.outputs.figures import drag_lift_side
from takeoff.outputs.report_csv import jump_summary, total_aero_force
from takeoff.results import JumpResult

A4_LANDSCAPE = (11.69, 8.27)
MUSCLE_GROUPS = {  # the study's Figure 10/11 groups: (muscles, coordinate they act about)
    "Ankle plantar flexors": (("gasmed", "gaslat", "soleus", "tibpost"), "ankle_angle"),
    "Knee extensors": (("recfem", "vaslat", "vasmed", "vasint"), "knee_angle"),
    "Hip extensors": (("glmax1", "glmax2", "glmax3", "semimem", "semiten", "bflh"), "hip_flexion"),
}
LUMBAR = ("lumbar_extension", "L5_S1_Flex_Ext")   # Rajagopal / Pose2Sim (Beaucage-Gauvreau spine) names
KINEMATICS = (("hip_flexion", "Hip flexion"), ("knee_angle", "Knee flexion"), ("ankle_angle", "Ankle dorsiflexion"),
              (LUMBAR, "Lumbar extension (L5-S1)"))
MOMENTS = (("hip_flexion", "Hip flexion moment (+ flexion)"), ("knee_angle", "Knee moment (− = extension)"),
           ("ankle_angle", "Ankle moment (− = plantar flexion)"), (LUMBAR, "Lumbar moment at L5-S1 (+ extension)"))


def _t(r: JumpResult) -> np.ndarray:
    return r.time - (r.time[r.release_index] if r.release_index is not None else r.time[-1])


def _mean_sd(results: list[JumpResult], values: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mean ± SD of curves on a common time-to-release grid (the overlap of all jumps)."""
    ts = [_t(r) for r in results]
    lo, hi = max(t[0] for t in ts), min(t[-1] for t in ts)
    dt = min(np.median(np.diff(t)) for t in ts)
    grid = np.arange(lo, hi + dt / 2, dt) if hi > lo else ts[0]
    stack = np.array([np.interp(grid, t, v) for t, v in zip(ts, values)])
    return grid, np.nanmean(stack, axis=0), np.nanstd(stack, axis=0)


def _side_series(r: JumpResult, base, side: str = "r") -> np.ndarray | None:
    """The right-side coordinate ``base``_r, or ``base`` itself for a midline one (first of several names)."""
    for b in (base,) if isinstance(base, str) else base:
        for name in (f"{b}_{side}", b):
            if name in r.coordinates:
                return r.coordinates[name]
    return None


MIN_JUMPS_FOR_SD = 3   # jumps an athlete's mean ± SD band needs


def _plot_jumps(ax, results, getter, ylabel, title, scale=1.0):
    curves = []
    for r in results:
        v = getter(r)
        if v is None:
            continue
        ax.plot(_t(r), v * scale, lw=1.0, alpha=0.6, label=f"jump {r.jump}")
        curves.append((r, v * scale))
    if len(curves) > 1:
        grid, m, sd = _mean_sd([c[0] for c in curves], [c[1] for c in curves])
        ax.plot(grid, m, color="k", lw=2, label="mean")
        if len(curves) >= MIN_JUMPS_FOR_SD:   # the SD of two curves is half their difference: not shown
            ax.fill_between(grid, m - sd, m + sd, color="k", alpha=0.15, label="± SD")
    ax.axvline(0, color="grey", ls="--", lw=0.8)
    ax.set_title(title, fontsize=10)
    ax.set_xlabel("time to release (s)")
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3)
    if not curves:
        ax.text(0.5, 0.5, "not available", ha="center", va="center", transform=ax.transAxes, color="grey")
    return curves


def _shade_air(ax):
    """Shade the time after release (t > 0): in the air the dynamics rest on the flight's few frames and are less
    reliable (the README's synthetic check: hip moments 1.1 N·m/kg RMS off there, 0.5 on the table)."""
    lo, hi = ax.get_xlim()
    if hi > 0:
        ax.axvspan(0, hi, color="0.92", zorder=0, lw=0)
        ax.set_xlim(lo, hi)


def _table(ax, header, rows, fontsize=8, col_widths=None):
    ax.axis("off")
    tbl = ax.table(cellText=rows, colLabels=header, loc="upper center", cellLoc="center", colWidths=col_widths)
    tbl.auto_set_font_size(False)
    tbl.set_fontsize(fontsize)
    tbl.scale(1, 2.2)
    lines = max((str(h).count("\n") + 1 for h in header), default=1)
    for (row, _), cell in tbl.get_celld().items():
        if row == 0:
            cell.set_facecolor("#dde6f0")
            cell.set_text_props(weight="bold")
            cell.set_height(cell.get_height() * (0.6 + 0.4 * lines))   # room for multi-line headers
    return tbl


def _fmt(v, digits=2):
    if v is None or (isinstance(v, float) and not np.isfinite(v)):
        return "–"
    return f"{v:.{digits}f}" if isinstance(v, float) else str(v)


def _largest_offset(offsets: dict | None) -> str:
    """'cam2 -0.38' for the camera furthest in time from the reference (offsets: camera -> frames, the result's
    ``quality["sync_offsets_frames"]``), '–' if none."""
    if not offsets:
        return "–"
    cam, off = max(offsets.items(), key=lambda kv: abs(float(kv[1])))
    return f"{cam} {float(off):+.2f}"


def _when(recorded_at: str | None) -> str:
    """'2026-02-14\n10:32:05' (UTC, to the second) from a result's ISO ``recorded_at``, '–' if unknown."""
    if not recorded_at:
        return "–"
    return recorded_at[:10] + "\n" + recorded_at[11:19]


def _notes(fig, notes: list[tuple[str, str]], top: float, bottom: float, width: int = 200, step: float = 0.019):
    """Failed jumps and warnings (text, colour) as wrapped lines from ``top`` down to ``bottom`` (figure
    fractions); what does not fit is counted in a last line that points to the summary CSV."""
    y = top
    for k, (text, col) in enumerate(notes):
        lines = textwrap.wrap(text, width, subsequent_indent="    ")
        if y - step * len(lines) < bottom:
            fig.text(0.05, y, f"… {len(notes) - k} more: see the warnings column of the summary CSV (and its error "
                     "column for a failed jump)",
                     fontsize=7, va="top", color="grey")
            return
        fig.text(0.05, y, "\n".join(lines), fontsize=7, va="top", color=col, linespacing=1.3)
        y -= step * len(lines) + 0.006


def write_athlete_report(results: list[JumpResult], path: str | Path, failed: list[dict] | None = None) -> Path:
    """Write the PDF report of one athlete's jumps (``results``, same athlete) to ``path`` atomically.
    ``failed``: rows {jump, stage, error} of jumps that did not complete, listed on the cover."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.backends.backend_pdf import PdfPages

    if not results:
        raise ValueError("no results to report")
    a = results[0].athlete
    rows = [jump_summary(r) for r in results]
    path = Path(path)
    with atomic_path(path) as tmp, PdfPages(tmp, metadata={"CreationDate": None}) as pdf:   # same jumps, same bytes
        # --- cover
        fig = plt.figure(figsize=A4_LANDSCAPE)
        fig.text(0.05, 0.92, f"Take-off analysis — {a.name}", fontsize=20, weight="bold")
        kit = f" (+ {a.equipment_kg:g} kg skis and boots)" if a.equipment_kg else ""
        fig.text(0.05, 0.87, f"athlete {a.id} · height {a.height_m:.2f} m · mass {a.mass_kg:.1f} kg{kit} · "
                             f"session {results[0].session} · {len(results)} jump(s)", fontsize=11)
        fig.text(0.05, 0.845, textwrap.fill(
            "Data quality: how far to trust each curve. The largest camera time offset found by synchronisation, "
            "the reprojection error of the triangulated keypoints, marker "
            "RMSE of the model fit, the residual force and moment at the pelvis (RMS of the three axes) on the table "
            "after the GRF estimate and in the flight after release, where no force can absorb them (moments there "
            "are less reliable), the largest reserve torque of static optimisation, the keypoint samples filled in "
            "gaps.", 150), fontsize=9, va="top")
        ax = fig.add_axes((0.05, 0.47, 0.9, 0.28))
        header = ["jump", "recorded\n(UTC)", "frames", "cameras", "sync\noffset\n(frames)",
                  "reprojection\nerror (px)", "marker\nRMSE (cm)",
                  "residual\nforce (N)\ntable / flight", "residual\nmoment (N·m)\ntable / flight",
                  "max\nreserve\n(N·m)", "gap-filled\npoints",
                  "status"]
        body = [[r["jump"], _when(res.recorded_at), r["frames"], r["cameras"],
                 _largest_offset(res.quality.get("sync_offsets_frames")),
                 _fmt(r["reprojection_mean_px"], 1),
                 _fmt(100 * r["marker_rmse_mean_m"], 2),
                 f"{_fmt(r['residual_force_rms_N'], 1)} / {_fmt(r.get('residual_force_rms_flight_N'), 1)}",
                 f"{_fmt(r['residual_moment_rms_Nm'], 1)} / {_fmt(r.get('residual_moment_rms_flight_Nm'), 1)}",
                 _fmt(r["max_reserve_Nm"], 1), r["points_filled"],
                 r["status"] + (", see warnings" if r.get("warnings") else "")] for r, res in zip(rows, results)]
        for f in failed or []:
            body.append([f.get("jump", "?"), "–", "–", "–", "–", "–", "–", "–", "–", "–", "–",
                         f"failed: {f.get('stage', '?')}"])
        _table(ax, header, body, fontsize=9,
               col_widths=[0.04, 0.08, 0.05, 0.06, 0.08, 0.085, 0.08, 0.11, 0.11, 0.06, 0.07, 0.125])
        notes = [(f"failed: {f.get('jump')}: {f.get('error', '')}", "#a00") for f in failed or []]
        notes += [(f"{r.jump}: {w}", "#a60") for r in results for w in r.quality.get("warnings") or []]
        _notes(fig, notes, top=0.43, bottom=0.09)
        fig.text(0.05, 0.05, "Frame: table frame (X along the table in the direction of travel, Y normal to the "
                             "table, Z to the right). Time 0 = release from the table edge.", fontsize=8, color="grey")
        pdf.savefig(fig)
        plt.close(fig)

        # --- kinematics
        fig, axes = plt.subplots(2, 2, figsize=A4_LANDSCAPE, constrained_layout=True)
        fig.suptitle("Take-off kinematics (right side)", fontsize=14, wrap=True)
        gain = results[0].settings.get("lumbar_flexion_gain")
        for ax, (coord, label) in zip(axes.ravel(), KINEMATICS):
            factor = 1.0
            if coord is LUMBAR and gain:   # a coupled spine: show the whole lumbar curve, not one joint's share
                label, factor = f"Lumbar extension, whole lumbar spine ({gain:.2f} x L5-S1)", gain
            _plot_jumps(ax, results, partial(_side_series, base=coord), "angle (deg)", label,
                        scale=factor * 180 / np.pi)
        axes[0, 0].legend(fontsize=8)
        pdf.savefig(fig)
        plt.close(fig)

        # --- GRF
        fig, axes = plt.subplots(2, 1, figsize=A4_LANDSCAPE, constrained_layout=True)
        fig.suptitle("Ground reaction force, both skis (body weights; estimated from the motion, split evenly between "
                     "the skis as in the study)", fontsize=13, wrap=True)
        for ax, (k, label) in zip(axes, ((1, "normal to the table"), (0, "along the table (− = braking)"))):
            _plot_jumps(ax, results, lambda r, k=k: sum(np.nan_to_num(l.force[:, k]) for l in r.grf.values())
                        / r.body_weight, "force (BW)", f"GRF {label}")
        axes[0].legend(fontsize=8)
        pdf.savefig(fig)
        plt.close(fig)

        # --- aerodynamics
        fig, axes = plt.subplots(2, 2, figsize=A4_LANDSCAPE, constrained_layout=True)
        fig.suptitle("Aerodynamic forces (drag along the air flow, lift perpendicular to it) from takeoff's database: "
                     "a physical surrogate of the ten body parts, not wind-tunnel or CFD data (docs/aero_db.md)",
                     fontsize=11, wrap=True)
        _plot_jumps(axes[0, 0], results, lambda r: drag_lift_side(r, total_aero_force(r))[:, 0], "force (N)",
                    "Total drag")
        _plot_jumps(axes[0, 1], results, lambda r: drag_lift_side(r, total_aero_force(r))[:, 1], "force (N)",
                    "Total lift")
        axes[0, 0].legend(fontsize=8)
        r0 = results[0]
        colours = plt.get_cmap("tab20").colors
        for ax, k, label in ((axes[1, 0], 0, "drag"), (axes[1, 1], 1, "lift")):
            for j, (part, load) in enumerate(r0.aero.items()):
                ax.plot(_t(r0), drag_lift_side(r0, np.nan_to_num(load.force))[:, k], lw=1, label=part,
                        color=colours[(2 * j) % 20 if j < 10 else (2 * j + 1) % 20], ls="-" if j < 10 else "--")
            ax.axvline(0, color="grey", ls="--", lw=0.8)
            ax.set_title(f"{label.capitalize()} per body part (jump {r0.jump})", fontsize=10)
            ax.set_xlabel("time to release (s)")
            ax.set_ylabel("force (N)")
            ax.grid(alpha=0.3)
        axes[1, 0].legend(fontsize=7, ncol=2)
        pdf.savefig(fig)
        plt.close(fig)

        # --- joint moments
        fig, axes = plt.subplots(2, 2, figsize=A4_LANDSCAPE, constrained_layout=True)
        fig.suptitle("Joint moments (right side, N·m/kg); shaded: in the air, less reliable (the flight's few frames)",
                     fontsize=14, wrap=True)
        for ax, (coord, label) in zip(axes.ravel(), MOMENTS):
            def get(r, c=coord):
                for b in (c,) if isinstance(c, str) else c:
                    for name in (f"{b}_r_moment", f"{b}_moment"):
                        if name in r.joint_moments:
                            return r.joint_moments[name] / r.athlete.mass_kg
                return None
            _plot_jumps(ax, results, get, "moment (N·m/kg)", label)
            _shade_air(ax)
        axes[0, 0].legend(fontsize=8)
        pdf.savefig(fig)
        plt.close(fig)

        # --- muscles
        if any(r.activations is not None for r in results):
            fig, axes = plt.subplots(2, 3, figsize=A4_LANDSCAPE, constrained_layout=True)
            fig.suptitle("Muscle activations (top) and torque contributions (bottom), right leg, mean of jumps; "
                         "shaded: in the air, less reliable", fontsize=13, wrap=True)
            for col, (group, (muscles, coord)) in enumerate(MUSCLE_GROUPS.items()):
                ax_a, ax_t = axes[0, col], axes[1, col]
                for m in muscles:
                    name = f"{m}_r"
                    rs = [r for r in results if r.activations is not None and name in r.activations]
                    if rs:
                        grid, mean, _ = _mean_sd(rs, [r.activations[name] for r in rs])
                        ax_a.plot(grid, mean, label=m)
                    tc = [r for r in rs if f"{coord}_r" in r.torque_contributions
                          and name in r.torque_contributions[f"{coord}_r"]]
                    if tc:
                        grid, mean, _ = _mean_sd(tc, [r.torque_contributions[f"{coord}_r"][name] for r in tc])
                        ax_t.plot(grid, mean, label=m)
                for ax, ylabel in ((ax_a, "activation (0–1)"), (ax_t, f"torque about {coord}_r (N·m)")):
                    ax.axvline(0, color="grey", ls="--", lw=0.8)
                    ax.set_xlabel("time to release (s)")
                    ax.set_ylabel(ylabel)
                    ax.grid(alpha=0.3)
                    if len(ax.lines) > 1:
                        ax.legend(fontsize=7)
                    else:
                        ax.text(0.5, 0.5, "not available", ha="center", va="center", transform=ax.transAxes,
                                color="grey")
                ax_a.set_title(group, fontsize=10)
                ax_a.set_ylim(0, 1.05)
                _shade_air(ax_a)
                _shade_air(ax_t)
            pdf.savefig(fig)
            plt.close(fig)

        # --- peaks
        fig = plt.figure(figsize=A4_LANDSCAPE)
        fig.text(0.05, 0.92, "Take-off and peak values", fontsize=16, weight="bold")
        ax = fig.add_axes((0.02, 0.2, 0.96, 0.58))
        header = ["jump", "take-off\nspeed\n(m/s)", "velocity\nnormal to\ntable (m/s)", "take-off\nangle\n(deg)",
                  "peak GRF\nnormal\n(BW)", "mean GRF\nnormal\n(BW)", "drag at\nrelease\n(N)",
                  "drag area\nat release\n(m²)", "lift at\nrelease\n(N)",
                  "forward\nangular\nmomentum\n(kg·m²/s)", "forward\nrotation\nrate\n(deg/s)",
                  "peak hip\nextension\nR / L\n(N·m/kg)", "peak knee\nextension\nR / L\n(N·m/kg)",
                  "peak ankle\nplantar-\nflexion R / L\n(N·m/kg)", "peak ankle\ndorsi-\nflexion R / L\n(N·m/kg)"]
        body = [[r["jump"], _fmt(r["takeoff_speed_m_s"]), _fmt(r["takeoff_velocity_normal_m_s"]),
                 _fmt(r["takeoff_angle_deg"], 1), _fmt(r["peak_grf_normal_BW"]), _fmt(r["mean_grf_normal_BW"]),
                 _fmt(r["aero_drag_at_release_N"], 1), _fmt(r["drag_area_at_release_m2"], 3),
                 _fmt(r["aero_lift_at_release_N"], 1), _fmt(r["takeoff_forward_angular_momentum_kgm2_s"], 1),
                 _fmt(r["takeoff_forward_rotation_rate_deg_s"], 0),
                 *(f"{_fmt(r.get(f'peak_{a}_r_moment_Nm_per_kg'))} / {_fmt(r.get(f'peak_{a}_l_moment_Nm_per_kg'))}"
                   for a in ("hip_extension", "knee_extension", "ankle_plantarflexion", "ankle_dorsiflexion"))]
                for r in rows]
        _table(ax, header, body, fontsize=8, col_widths=[0.035] + [0.063] * 10 + [0.085] * 4)
        fig.text(0.05, 0.895, textwrap.fill(
            "At release: the CoM's speed, its velocity normal to the table (what the push adds) and the angle of its "
            "path above the table; drag along the air flow, drag area = drag / (½ρw²), lift perpendicular to the "
            "flow. Angular momentum about the CoM the jumper's body (without skis and boots) takes into the flight "
            "(its first 0.1 s), forward (head towards the skis) positive, and the rate the whole body rotates with; "
            "the summary CSV adds it made dimensionless, H / (m h √(gh)), and its spread. Joint moments: the "
            "largest on the table (up to release) in each direction named, right / left, "
            "per kg of body mass (in the in-run's crouch the ski boot's forward-lean support supplies part of the "
            "dorsiflexion moment; the model has no boot, so it is the joint's).",
            170), fontsize=8, va="top")
        pdf.savefig(fig)
        plt.close(fig)
        _kinematics_page(pdf, rows)
    return path


def _kinematics_page(pdf, rows: list[dict]) -> None:
    """The push's kinematic figures per jump (``takeoff.outputs.figures.kinematic_figures``)."""
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=A4_LANDSCAPE)
    fig.text(0.05, 0.92, "Take-off kinematics", fontsize=16, weight="bold")
    fig.text(0.05, 0.895, textwrap.fill(
        "Knee: the inner knee angle (180° = straight); hip: the trunk-thigh angle; ankle: the shank-ski angle; mean "
        "of both legs. Trunk: its inclination above the table (90° = upright). Crouch: the smallest knee angle "
        "before the push's peak. Peak knee extension velocity: on the table or in the first 0.1 s of flight, with "
        "its time to release and the balls of the feet's distance to the edge (negative: before the edge; positive: "
        "the legs still speeding up in the air, a late take-off). Push: from the last frame under 10 % of that peak "
        "to release. Knee, hip and ankle (so the velocity and the push too) are of the smoothed inverse kinematics; "
        "the trunk and the feet of the motion low-passed for the inverse dynamics at the cutoff shown.",
        170), fontsize=8, va="top")
    ax = fig.add_axes((0.02, 0.2, 0.96, 0.6))
    header = ["jump", "crouch\nknee\n(deg)", "knee at\nrelease\n(deg)", "hip at\nrelease\n(deg)",
              "ankle at\nrelease\n(deg)", "trunk at\nrelease\n(deg)", "peak knee\nextension\nvelocity\n(deg/s)",
              "its time\nto release\n(s)", "its distance\nto the edge\n(m)", "push\nduration\n(s)",
              "dynamics'\nlow-pass\n(Hz)"]
    body = [[r["jump"], _fmt(r.get("crouch_knee_angle_deg"), 1), _fmt(r.get("release_knee_angle_deg"), 1),
             _fmt(r.get("release_hip_angle_deg"), 1), _fmt(r.get("release_ankle_angle_deg"), 1),
             _fmt(r.get("release_trunk_angle_deg"), 1), _fmt(r.get("peak_knee_extension_velocity_deg_s"), 0),
             _fmt(r.get("peak_knee_extension_velocity_time_to_release_s"), 3),
             _fmt(r.get("peak_knee_extension_velocity_distance_to_edge_m"), 2), _fmt(r.get("push_duration_s"), 3),
             _fmt(r.get("filter_cutoff_hz"), 1)]
            for r in rows]
    _table(ax, header, body, fontsize=8, col_widths=[0.06] + [0.09] * 10)
    pdf.savefig(fig)
    plt.close(fig)
