"""Run directories that lose nothing and mix nothing.

A run directory holds ``record.parquet`` (schema: README.md), ``summary.json`` (with
``"complete"`` and, for a run that stopped early, the ``"reason"``), ``scenario.json`` (the
validated scenario, every field), ``faults.json`` (the ground-truth fault log and the specs,
when faults were given), ``modes.json`` (the executive's mode changes, closed loop),
``measurements.parquet`` (when recorded) and the figures (drawn afterwards, by the CLI or
``awareness plot``).

Rules: the directory is checked before simulating (:func:`check_out_dir`: not a file,
writable, empty unless overwriting an older run directory); everything is written into a
temporary directory beside it and renamed into place (:func:`write_run_dir`), so the files of an
older run never sit beside new ones and a reader never sees half a directory; if the directory
cannot take the run after all, the run is kept beside it. Every failure is a
:class:`RunDirError` naming the directory.
"""

from __future__ import annotations

import dataclasses
import json
import os
import secrets
import shutil
import time
from pathlib import Path

from awareness.harness.record import RunRecord, json_safe


class RunDirError(Exception):
    """The run directory cannot be used or written; the message starts with its path."""


#: What a run directory may hold; --overwrite replaces only a directory holding one of these
#: (so ``--out ~ --overwrite`` cannot wipe a home directory).
RUN_MARKERS = ("summary.json", "record.parquet")


def _nearest_existing(path: Path) -> Path:
    """``path`` or its nearest ancestor that exists (``Path.exists`` is False under a file)."""
    for p in (path, *path.parents):
        if os.path.lexists(p):
            return p
    return Path(path.anchor)


def check_out_dir(out_dir: str | Path, overwrite: bool = False) -> Path:
    """Check that ``out_dir`` can receive a run: not a file, empty (or, with ``overwrite``, an
    older run directory), not the current directory, and its parent writable (or creatable).
    Raises RunDirError; creates nothing."""
    out = Path(out_dir)
    full = Path(os.path.abspath(out))
    if out.exists() and not out.is_dir():
        raise RunDirError(f"{out}: exists and is not a directory")
    if out.is_dir():
        try:
            entries = sorted(p.name for p in out.iterdir())
        except OSError as exc:
            raise RunDirError(f"{out}: cannot be read ({exc.strerror or exc})") from None
        if entries:
            shown = ", ".join(entries[:5]) + (", ..." if len(entries) > 5 else "")
            if not overwrite:
                raise RunDirError(
                    f"{out}: is not empty ({shown}); choose another directory or pass "
                    "--overwrite to replace it"
                )
            if not any(m in entries for m in RUN_MARKERS):
                raise RunDirError(
                    f"{out}: is not empty ({shown}) and is not a run directory (no "
                    f"{' or '.join(RUN_MARKERS)}); not replaced, even with --overwrite"
                )
        try:
            cwd = Path(os.getcwd())
        except OSError:  # the current directory was removed: it cannot be inside out
            cwd = None
        if cwd is not None and (cwd == full or full in cwd.parents):
            raise RunDirError(f"{out}: is (or holds) the current directory; choose another")
    parent = full.parent
    base = _nearest_existing(parent)
    if not base.is_dir():
        raise RunDirError(f"{out}: cannot be written ({base} is not a directory)")
    try:
        os.rmdir(_mkdir_unique(base, f".{full.name}.probe-"))
    except OSError as exc:
        raise RunDirError(f"{out}: cannot be written ({exc.strerror or exc})") from None
    return out


def _mkdir_unique(parent: Path, prefix: str) -> Path:
    """A new directory ``parent/prefix<random>``, with the permissions ``mkdir`` gives (the
    umask applies; tempfile.mkdtemp would make it private, 0700)."""
    for _ in range(100):
        p = parent / f"{prefix}{secrets.token_hex(4)}"
        try:
            os.mkdir(p)
        except FileExistsError:
            continue
        return p
    raise FileExistsError(f"no unused name {prefix}* in {parent}")


def write_run_dir(record: RunRecord, out_dir: str | Path, overwrite: bool = False) -> Path:
    """Write ``record`` as a run directory at ``out_dir`` (see the module docstring).

    The files are written first, into a temporary directory beside ``out_dir``; if ``out_dir``
    then cannot take them (it filled up meanwhile, say), they are kept in a new directory
    beside it, named in the RunDirError: what was computed is not thrown away."""
    out = Path(out_dir)
    full = Path(os.path.abspath(out))
    parent = full.parent
    try:
        parent.mkdir(parents=True, exist_ok=True)
        tmp = _mkdir_unique(parent, f".{full.name}.tmp-")
    except OSError as exc:
        check_out_dir(out, overwrite)  # the clearer message, if it has one
        raise RunDirError(f"{out}: cannot be written ({exc.strerror or exc})") from None
    try:
        _write_files(record, tmp)
    except OSError as exc:
        shutil.rmtree(tmp, ignore_errors=True)
        raise RunDirError(f"{out}: cannot be written ({exc.strerror or exc})") from None
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    try:
        check_out_dir(out, overwrite)
        _move_into_place(tmp, full)
    except (RunDirError, OSError) as exc:
        msg = str(exc) if isinstance(exc, RunDirError) else f"{out}: cannot be written ({exc})"
        kept = _keep(tmp, full)
        raise RunDirError(f"{msg}; the run was written to {kept} instead") from None
    return out


def _move_into_place(tmp: Path, out: Path) -> None:
    if not os.path.lexists(out):
        os.rename(tmp, out)
        return
    old = _mkdir_unique(out.parent, f".{out.name}.old-")
    os.rmdir(old)
    os.rename(out, old)
    try:
        os.rename(tmp, out)
    except OSError:
        os.rename(old, out)  # put the older run back
        raise
    shutil.rmtree(old, ignore_errors=True)


def _keep(tmp: Path, out: Path) -> Path:
    """Rename ``tmp`` to a visible, unused name beside ``out``."""
    stamp = time.strftime("%Y%m%d-%H%M%S")
    for k in range(1000):
        kept = out.parent / (f"{out.name}-{stamp}" + (f"-{k}" if k else ""))
        if not os.path.lexists(kept):
            try:
                os.rename(tmp, kept)
            except OSError:
                continue
            return kept
    return tmp


def _write_files(record: RunRecord, d: Path) -> None:
    from faults.log import write_fault_log

    record.write_parquet(d / "record.parquet")
    summary = json_safe(record.summary())
    (d / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    scenario = json_safe(dataclasses.asdict(record.scenario))
    (d / "scenario.json").write_text(json.dumps(scenario, indent=2) + "\n")
    if record.fault_specs:
        write_fault_log(d / "faults.json", record.fault_log, record.fault_specs)
    if "mode" in record.table:  # closed loop: the executive's mode changes, even if none
        (d / "modes.json").write_text(json.dumps(json_safe(list(record.modes)), indent=2) + "\n")
    if record.measurements is not None:
        record.write_measurements_parquet(d / "measurements.parquet")
    if record.innovations is not None:
        record.write_innovations_parquet(d / "innovations.parquet")
    if record.awareness is not None:
        record.write_alarms_parquet(d / "alarms.parquet")
        record.write_statistics_parquet(d / "detector_statistics.parquet")
        aw = {k: record.awareness[k] for k in ("diagnoses", "actions", "thresholds")}
        (d / "awareness.json").write_text(json.dumps(json_safe(aw), indent=2) + "\n")


__all__ = ["RUN_MARKERS", "RunDirError", "check_out_dir", "write_run_dir"]
