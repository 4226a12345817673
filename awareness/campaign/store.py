"""A campaign's directory, which loses nothing:

* ``campaign.json``: the header, written once (atomically) when the campaign starts: the
  spec, the hashes of the spec (what a run's result depends on), of the resolved scenario and
  of the code (the package version and the source files of sim/, faults/ and awareness/; ``git
  describe`` beside it, for information), and the platform's ``bits_key``;
* ``manifest.jsonl``: append-only, one JSON line per finished run (its row, with ``status``
  "ok" or "failed" and, when failed, the traceback), each line flushed and fsynced before the
  next run is taken as done. A line cut short by a kill is dropped on the next open;
* ``stats/run_000137.parquet``: run 137's detector statistics (awareness.campaign.outcome
  .stats_columns), written (atomically) before its manifest line;
* ``summaries.parquet``: the runs table, rebuilt from the manifest (atomically).

One campaign process at a time: :meth:`CampaignStore.lock` holds an exclusive ``flock``.
"""

from __future__ import annotations

import contextlib
import fcntl
import hashlib
import json
import os
import subprocess
import time
from collections.abc import Iterator, Mapping
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np

from awareness.harness.record import json_safe

ROOT = Path(__file__).resolve().parents[2]
#: The packages whose sources make a run's result.
CODE_PACKAGES = ("sim", "faults", "awareness")
#: Sources that cannot change a run's result (command lines, reports, the warm-up).
CODE_EXCLUDED = (
    "awareness/cli.py",
    "awareness/campaign/cli.py",
    "awareness/campaign/__main__.py",
    "awareness/campaign/report.py",
)


class CampaignStoreError(Exception):
    """The campaign directory cannot be used as asked; the message says why and what to do."""


def _sha(data: Any) -> str:
    text = json.dumps(json_safe(data), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()


def code_hash() -> str:
    """sha256 over the path and bytes of every .py file of :data:`CODE_PACKAGES` (but
    :data:`CODE_EXCLUDED`), in path order."""
    h = hashlib.sha256()
    for pkg in CODE_PACKAGES:
        for path in sorted((ROOT / pkg).rglob("*.py")):
            rel = path.relative_to(ROOT).as_posix()
            if "__pycache__" in rel or rel in CODE_EXCLUDED:
                continue
            h.update(rel.encode() + b"\0" + path.read_bytes() + b"\0")
    return h.hexdigest()


def git_describe() -> str | None:
    """``git describe --always --dirty`` of the source tree, or None (no git, not a clone)."""
    try:
        out = subprocess.run(
            ["git", "-C", str(ROOT), "describe", "--always", "--dirty"],
            capture_output=True, text=True, timeout=10, check=False,
        )  # fmt: skip
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout.strip() or None


def package_version() -> str:
    try:
        return metadata.version("awareness")
    except metadata.PackageNotFoundError:
        return "unknown"


def make_header(spec_identity: Mapping, scenario: Any, spec_dict: Mapping) -> dict[str, Any]:
    """The header of a campaign: its spec and the three hashes a resume compares."""
    import dataclasses

    from awareness.harness.platform import platform_info

    return {
        "format": 1,
        "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        "spec": json_safe(spec_dict),
        "hashes": {
            "spec": _sha(spec_identity),
            "scenario": _sha(dataclasses.asdict(scenario)),
            "code": code_hash(),
        },
        "scenario_name": scenario.run.name,
        "false_alarm_rate_per_h": scenario.awareness.false_alarm_rate_per_h,
        "version": package_version(),
        "git": git_describe(),
        "bits_key": platform_info().get("bits_key"),
    }


def _atomic_write(path: Path, write) -> None:
    """``write(tmp_path)`` then rename onto ``path`` (a reader never sees half a file)."""
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    try:
        write(tmp)
        with open(tmp, "rb") as f:
            os.fsync(f.fileno())
        os.replace(tmp, path)
    finally:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)


class CampaignStore:
    """The files of one campaign directory (module docstring)."""

    def __init__(self, out_dir: str | Path) -> None:
        self.dir = Path(out_dir)
        self.header_path = self.dir / "campaign.json"
        self.manifest_path = self.dir / "manifest.jsonl"
        self.table_path = self.dir / "summaries.parquet"
        self.stats_dir = self.dir / "stats"

    # --- one writer -----------------------------------------------------------------------

    @contextlib.contextmanager
    def lock(self) -> Iterator[None]:
        """Hold the directory for this process (CampaignStoreError if another holds it)."""
        if self.dir.exists() and not self.dir.is_dir():
            raise CampaignStoreError(f"{self.dir}: exists and is not a directory")
        if self.dir.is_dir():
            entries = sorted(p.name for p in self.dir.iterdir())
            if entries and not {"campaign.json", "manifest.jsonl", ".lock"} & set(entries):
                shown = ", ".join(entries[:5]) + (", ..." if len(entries) > 5 else "")
                raise CampaignStoreError(
                    f"{self.dir}: is not empty ({shown}) and is not a campaign directory; "
                    "choose another --out"
                )
        self.stats_dir.mkdir(parents=True, exist_ok=True)
        fd = os.open(self.dir / ".lock", os.O_RDWR | os.O_CREAT, 0o644)
        try:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                raise CampaignStoreError(
                    f"{self.dir}: another campaign process is writing here; wait for it or "
                    "choose another --out"
                ) from None
            yield
        finally:
            os.close(fd)

    # --- the header -----------------------------------------------------------------------

    def read_header(self) -> dict[str, Any] | None:
        if not self.header_path.exists():
            return None
        try:
            return json.loads(self.header_path.read_text())
        except (OSError, ValueError) as exc:
            raise CampaignStoreError(f"{self.header_path}: cannot be read ({exc})") from None

    def open(self, header: dict[str, Any], force: bool = False) -> list[str]:
        """Start or resume: write the header of a new campaign, or compare it with the
        existing one. A changed hash is refused (CampaignStoreError) unless ``force``, which
        takes the new header and keeps the old ones under ``"history"``; returns what changed."""
        old = self.read_header()
        if old is None:
            if self.manifest_path.exists() and self.manifest_path.stat().st_size:
                raise CampaignStoreError(
                    f"{self.dir}: has a manifest but no campaign.json; not a campaign started "
                    "by this tool (choose another --out)"
                )
            self._write_header(header)
            return []
        changed = [k for k, v in header["hashes"].items() if old.get("hashes", {}).get(k) != v]
        if changed and not force:
            raise CampaignStoreError(
                f"{self.dir}: the {' and the '.join(changed)} changed since this campaign "
                f"started ({self.header_path}); its finished runs would not be comparable with "
                "new ones. Resume with the same spec, scenario and code, choose another --out, "
                "or pass --force to go on anyway"
            )
        if changed:
            history = [*old.pop("history", []), old]
            self._write_header({**header, "history": history})
        return changed

    def _write_header(self, header: dict[str, Any]) -> None:
        text = json.dumps(json_safe(header), indent=2) + "\n"
        _atomic_write(self.header_path, lambda p: p.write_text(text))

    # --- the manifest ---------------------------------------------------------------------

    def entries(self) -> list[dict[str, Any]]:
        """The manifest's entries in order (a last line cut short by a kill is left out)."""
        if not self.manifest_path.exists():
            return []
        out = []
        with open(self.manifest_path, "rb") as f:
            for line in f:
                if not line.endswith(b"\n"):
                    break  # cut short: the run was not finished as far as the manifest says
                out.append(json.loads(line))
        return out

    def finished(self) -> dict[int, dict[str, Any]]:
        """Index -> entry of every run the manifest holds (the first, should one be twice)."""
        out: dict[int, dict[str, Any]] = {}
        for e in self.entries():
            out.setdefault(int(e["index"]), e)
        return out

    def _trim(self) -> None:
        """Cut a last line left without its newline (a kill mid-write) before appending."""
        if not self.manifest_path.exists():
            return
        with open(self.manifest_path, "rb+") as f:
            data = f.read()
            if data and not data.endswith(b"\n"):
                f.truncate(data.rfind(b"\n") + 1)
                f.flush()
                os.fsync(f.fileno())

    @contextlib.contextmanager
    def appender(self) -> Iterator:
        """``append(entry)``: one line, flushed and fsynced before it returns."""
        self._trim()
        with open(self.manifest_path, "a", encoding="utf-8") as f:

            def append(entry: Mapping[str, Any]) -> None:
                f.write(json.dumps(json_safe(dict(entry)), separators=(",", ":")) + "\n")
                f.flush()
                os.fsync(f.fileno())

            yield append
        with contextlib.suppress(OSError):  # the new directory entry, once
            dfd = os.open(self.dir, os.O_RDONLY)
            try:
                os.fsync(dfd)
            finally:
                os.close(dfd)

    # --- per-run statistics ---------------------------------------------------------------

    def stats_path(self, index: int) -> Path:
        return self.stats_dir / f"run_{index:06d}.parquet"

    def write_stats(self, index: int, columns: Mapping[str, np.ndarray]) -> Path:
        """Run ``index``'s detector statistics as Parquet (atomically); returns its path."""
        import pyarrow as pa
        import pyarrow.parquet as pq

        types = {"test": pa.string(), "kind": pa.string()}
        table = pa.table(
            {
                k: pa.array(list(v) if k in types else v, type=types.get(k))
                for k, v in columns.items()
            }
        )
        path = self.stats_path(index)
        _atomic_write(path, lambda p: pq.write_table(table, p))
        return path

    def read_stats(self, index: int) -> dict[str, np.ndarray] | None:
        import pyarrow.parquet as pq

        path = self.stats_path(index)
        if not path.exists():
            return None
        t = pq.read_table(path)
        return {name: t.column(name).to_numpy(zero_copy_only=False) for name in t.column_names}

    # --- the runs table -------------------------------------------------------------------

    def rebuild_table(self) -> Path:
        """summaries.parquet from the manifest: one row per run, by index; a column per key
        any entry has (null where an entry has none)."""
        import pyarrow as pa
        import pyarrow.parquet as pq

        rows = sorted(self.finished().values(), key=lambda e: e["index"])
        keys: dict[str, None] = {}
        for r in rows:
            keys.update(dict.fromkeys(r))
        columns = {k: _column([r.get(k) for r in rows]) for k in keys}
        table = pa.table(columns) if columns else pa.table({"index": pa.array([], pa.int64())})
        _atomic_write(self.table_path, lambda p: pq.write_table(table, p))
        return self.table_path


def _column(values: list) -> Any:
    """A pyarrow array of one column: numbers mixing ints and floats become floats."""
    import pyarrow as pa

    present = [v for v in values if v is not None]
    if present and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in present):
        if any(isinstance(v, float) for v in present):
            return pa.array([None if v is None else float(v) for v in values], pa.float64())
        return pa.array(values, pa.int64())
    if present and not all(isinstance(v, type(present[0])) for v in present):
        return pa.array([None if v is None else json.dumps(v) for v in values], pa.string())
    return pa.array(values)


def read_table(out_dir: str | Path) -> dict[str, np.ndarray]:
    """summaries.parquet as columns (rebuilt from the manifest first if it is older)."""
    import pyarrow.parquet as pq

    store = CampaignStore(out_dir)
    if not store.manifest_path.exists():
        raise CampaignStoreError(f"{store.dir}: no manifest.jsonl (not a campaign directory)")
    if (
        not store.table_path.exists()
        or store.table_path.stat().st_mtime_ns < store.manifest_path.stat().st_mtime_ns
    ):
        store.rebuild_table()
    t = pq.read_table(store.table_path)
    return {name: t.column(name).to_numpy(zero_copy_only=False) for name in t.column_names}


__all__ = [
    "CampaignStore",
    "CampaignStoreError",
    "code_hash",
    "git_describe",
    "make_header",
    "read_table",
]
