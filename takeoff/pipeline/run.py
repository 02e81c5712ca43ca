"""``run_session``: every jump of a session (in parallel processes or on Dask), then the per-athlete PDF and CSV,
the session summary and the run log. One failing jump never stops the others."""
from __future__ import annotations

import json
import re
import sys
import time
from pathlib import Path

from takeoff.errors import InputError
from takeoff.fileio import atomic_write_text
from takeoff.pipeline.cache import to_jsonable
from takeoff.pipeline.executor import JobOutcome, run_jobs
from takeoff.pipeline.process import JumpJob, jump_output_files, process_jump
from takeoff.pipeline.session import load_session

SUMMARY_COLUMNS = ("athlete", "jump", "status", "frames", "cameras", "reprojection_mean_px", "marker_rmse_mean_m",
                   "takeoff_speed_m_s", "peak_grf_normal_BW", "residual_force_rms_N", "residual_moment_rms_Nm",
                   "max_reserve_Nm")


TEMPORARY = re.compile(r"^\..+\.[A-Za-z0-9_]{8}\.tmp")   # fileio.atomic_path's names
STALE_TEMPORARY_S = 3600.0   # a temporary file this old belongs to no running write


def default_out(session_folder: Path) -> Path:
    return session_folder / "takeoff-results"


def run_session(folder: str | Path, out: str | Path | None = None, jobs: int = 1, only: str | None = None,
                force: bool = False, executor: str = "process", scheduler: str | None = None, images: bool = True,
                quiet: bool = False) -> dict:
    """Process the session's jumps; returns {"rows": [...], "out": path, "failed": n}."""
    folder = Path(folder)
    session = load_session(folder)
    out = Path(out) if out is not None else default_out(folder)
    jumps = [j for j in session.jumps if only is None or j.athlete == only]
    if not jumps:
        raise InputError(f"no jumps of athlete {only!r} (athletes: {', '.join(session.athletes)})", session.file)
    claim_output_folder(out, session)
    _remove_stale_temporaries(out)
    start = time.perf_counter()
    work = [(j.key, JumpJob(str(folder), j.key, str(out), force, images, quiet)) for j in jumps]

    def done(o: JobOutcome) -> None:
        state = "ok" if o.ok else f"FAILED in {o.stage}: {o.error}"
        print(f"[{o.key}] {state} ({o.seconds:.1f} s)", file=sys.stderr, flush=True)

    try:
        outcomes = run_jobs(work, process_jump, n_jobs=jobs, executor=executor, scheduler=scheduler, on_done=done)
    except KeyboardInterrupt:
        _log_interrupted(out, session, time.perf_counter() - start)
        raise
    rows, failed_by_athlete = [], {}
    for (key, job), o in zip(work, outcomes):
        j = next(x for x in jumps if x.key == key)
        if o.ok:
            rows.append(o.value)
        else:
            row = {"athlete": j.athlete, "name": session.athletes[j.athlete].name, "jump": j.jump,
                   "status": f"failed: {o.stage}", "stage": o.stage, "error": o.error}
            stale = jump_output_files(out / "jumps", key)
            for f in stale:   # an earlier run's files would pass for results of inputs that no longer hold
                f.unlink()
            if stale:
                row["error"] += f" (the {len(stale)} output files of an earlier run of this jump were removed)"
            rows.append(row)
            failed_by_athlete.setdefault(j.athlete, []).append(row)
    _athlete_outputs(session, rows, failed_by_athlete, out)
    session_rows = _merge_with_earlier_rows(session, out, rows) if only is not None else rows
    _write_session_summary(out, session_rows)
    from takeoff.outputs.foxglove_layout import write_layout

    write_layout(out / LAYOUT_FILE, session.cameras.names)
    _log(out, session, outcomes, rows, time.perf_counter() - start)
    if not quiet:
        print(summary_table(rows))
    return {"rows": rows, "out": str(out), "failed": sum(not o.ok for o in outcomes)}


LAYOUT_FILE = "takeoff_layout.json"   # the Foxglove / Lichtblick layout for the jumps' MCAP logs
MARKER = ".takeoff-results"   # in every output folder takeoff writes: the session whose results it holds
INPUT_FOLDERS = ("videos", "calibration", "keypoints")


def claim_output_folder(out: Path, session) -> None:
    """Make ``out`` this session's output folder, or refuse (InputError naming it) when it is the session folder
    or one of its input folders, holds the results of another session, or holds files takeoff did not write: a
    run deletes and replaces the files of its jumps there, so it must own the folder. A folder an earlier version
    wrote (with a run.log that starts as takeoff's) is adopted. The marker holds the session.toml's path relative
    to the folder, so a session copied, moved or renamed together with its results keeps them; a folder whose
    recorded session.toml is gone is adopted too."""
    import os

    out, folder = out.resolve(), session.folder.resolve()
    inputs = [folder / sub for sub in INPUT_FOLDERS]
    if out == folder or any(out == p or p in out.parents for p in inputs) or (out / "session.toml").exists():
        raise InputError("--out is the session folder or one of its input folders: the results would mix with the "
                         "inputs; give another folder (default: SESSION/takeoff-results)", out)
    marker = out / MARKER
    mine = session.file.resolve()
    if marker.is_file():
        found = marker.read_text(encoding="utf-8", errors="replace").strip()
        recorded = (out / found).resolve() if found else mine
        if recorded != mine and recorded.is_file() and folder not in out.parents:
            raise InputError(f"this folder holds the results of another session ({recorded}); give each session "
                             "its own --out", out)
    elif out.is_dir() and any(out.iterdir()) and not _written_by_takeoff(out):
        raise InputError("this folder holds files takeoff did not write; a run replaces and deletes the files of "
                         "its jumps there, so give an empty or new --out", out)
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(marker, os.path.relpath(mine, out) + "\n")


def _written_by_takeoff(out: Path) -> bool:
    """An output folder of an earlier takeoff version: its run.log starts with a takeoff run's header."""
    try:
        with open(out / "run.log", encoding="utf-8", errors="replace") as fh:
            return fh.readline().startswith("takeoff run of session ")
    except OSError:
        return False


def _remove_stale_temporaries(out: Path, older_than_s: float = STALE_TEMPORARY_S) -> None:
    """Delete the temporary files (and a jump's staging folders) an atomic write leaves when its process is
    killed (``.<name>.<8 chars>.tmp*``), once they are ``older_than_s`` old: a run writing into the same folder at
    the same time keeps its own."""
    import shutil

    now = time.time()
    for p in out.rglob(".*.tmp*"):
        try:
            if TEMPORARY.match(p.name) and now - p.stat().st_mtime > older_than_s:
                if p.is_dir():
                    shutil.rmtree(p, ignore_errors=True)
                elif p.is_file():
                    p.unlink()
        except FileNotFoundError:   # renamed or removed by its writer meanwhile
            pass


def _merge_with_earlier_rows(session, out: Path, rows: list[dict]) -> list[dict]:
    """The session summary after a run of some athletes (``--only``): this run's rows, and the earlier run's
    rows of the session's other jumps, in the session's jump order."""
    earlier = []
    try:
        earlier = json.loads((out / "session_summary.json").read_text())
    except (OSError, ValueError):
        pass
    by_key = {(r.get("athlete"), r.get("jump")): r for r in earlier if isinstance(r, dict)}
    by_key.update({(r["athlete"], r["jump"]): r for r in rows})
    return [by_key[(j.athlete, j.jump)] for j in session.jumps if (j.athlete, j.jump) in by_key]


def _athlete_outputs(session, rows, failed_by_athlete, out: Path) -> None:
    from takeoff.outputs import load_result
    from takeoff.outputs.report_csv import write_summary_csv
    from takeoff.outputs.report_pdf import write_athlete_report

    adir = out / "athletes"
    for aid in session.athletes:
        mine = [r for r in rows if r["athlete"] == aid]
        if not mine:
            continue
        ok = [r for r in mine if r.get("status") == "ok"]
        write_summary_csv(_table_rows(mine), adir / f"{aid}_summary.csv")
        if ok:
            results = [load_result(r["result"]) for r in ok]
            write_athlete_report(results, adir / f"{aid}_report.pdf", failed=failed_by_athlete.get(aid))


def _table_rows(rows: list[dict]) -> list[dict]:
    """Summary rows without the fields that are not table columns (stage timings, the result's path)."""
    return [{k: v for k, v in r.items() if k not in ("stage_seconds", "result", "warning_list")} for r in rows]


def _write_session_summary(out: Path, rows: list[dict]) -> None:
    from takeoff.outputs.report_csv import write_summary_csv

    write_summary_csv(_table_rows(rows), out / "session_summary.csv")
    atomic_write_text(out / "session_summary.json", json.dumps(to_jsonable(rows), indent=1))


def _log(out: Path, session, outcomes, rows, seconds: float) -> None:
    """Append this run's section to ``run.log`` (earlier runs' sections stay above it)."""
    stamp = time.strftime("%Y-%m-%d %H:%M:%S")
    lines = [f"takeoff run of session {session.name!r} ({session.folder}), {stamp}", f"total {seconds:.1f} s", ""]
    for o, r in zip(outcomes, rows):
        lines.append(f"== {o.key}: {'ok' if o.ok else 'FAILED in stage ' + str(o.stage)} ({o.seconds:.1f} s)")
        if o.ok:
            lines.append("stage seconds: " + json.dumps({k: round(v, 3) for k, v in r["stage_seconds"].items()}))
            lines += [f"warning: {w}" for w in r.get("warning_list") or []]
        else:
            lines.append(f"error: {o.error}")
            # a traceback only for an unexpected error (a bug to report); an input refusal's message says the fix
            lines.append(o.detail if o.detail else "(refused by a check of the inputs: no traceback; the error "
                                                   "above says what to change)")
    _append_log(out, lines)


def _append_log(out: Path, lines: list[str]) -> None:
    """Append one run's section (``lines``) to ``out/run.log``, atomically; earlier sections stay above it."""
    try:
        before = (out / "run.log").read_text()
    except OSError:
        before = ""
    atomic_write_text(out / "run.log", before + ("\n" if before else "") + "\n".join(lines) + "\n")


def _log_interrupted(out: Path, session, seconds: float) -> None:
    """Append an interrupted run's section to ``run.log``: its jumps' earlier outputs are whole (a jump's files
    are replaced as a set), the summaries are those of the run before."""
    stamp = time.strftime("%Y-%m-%d %H:%M:%S")
    lines = [f"takeoff run of session {session.name!r} ({session.folder}), {stamp}",
             f"INTERRUPTED after {seconds:.1f} s: the jumps it had not finished keep their earlier outputs, and the "
             "summaries and reports are those of the run before"]
    _append_log(out, lines)


def summary_table(rows: list[dict]) -> str:
    """The final per-jump table printed after a run."""
    def cell(v):
        if isinstance(v, float):
            return f"{v:.3g}"
        return str(v) if v is not None else "-"
    head = list(SUMMARY_COLUMNS)
    body = [[cell(r.get(c)) for c in head] for r in rows]
    widths = [max(len(h), *(len(b[i]) for b in body)) for i, h in enumerate(head)]
    fmt = "  ".join(f"{{:<{w}}}" for w in widths)
    lines = [fmt.format(*head), fmt.format(*("-" * w for w in widths))] + [fmt.format(*b) for b in body]
    return "\n".join(lines)
