"""The run record: truth, commands, modes, power, data and link side by side, one row per
record step, saved as Parquet (schema in README.md) with a JSON summary beside it.

Columns are declared once (``Column``: name, unit, a getter on the world, width). Vector
quantities are flattened to ``name_0 .. name_{n-1}`` (or ``_x/_y/_z`` for 3-vectors in a frame).
Storage is preallocated float64 (one dtype, one copy per row); :meth:`Recorder.table` casts each
column to its declared type (``Column.dtype``: modes and counters int64, flags bool). A
one-day run at the default 10 s record step holds 8641 rows x ~130 columns, about 9 MB.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from awareness.harness.record import DTYPES


@dataclass(frozen=True)
class Column:
    name: str
    unit: str
    get: Callable[[object], object]
    width: int = 1
    suffixes: tuple[str, ...] | None = None
    doc: str = ""
    #: "float", "int" (modes, counters) or "bool" (flags): the type of the column in a record.
    dtype: str = "float"
    #: Which of :meth:`Recorder.append`'s sources ``get`` reads: 0 the World, 1 the onboard
    #: software. Getters take their source as an argument and capture no object, so that a
    #: recorder copied with its run (Run.fork) reads the copy.
    source: int = 0

    def names(self) -> list[str]:
        if self.width == 1:
            return [self.name]
        suffixes = self.suffixes or tuple(str(k) for k in range(self.width))
        return [f"{self.name}_{s}" for s in suffixes]


XYZ = ("x", "y", "z")
QUAT = ("x", "y", "z", "w")


class Recorder:
    """Preallocated table of ``columns`` with room for ``n_rows`` rows."""

    def __init__(self, columns: Sequence[Column], n_rows: int) -> None:
        self.columns = list(columns)
        self._names = [n for c in self.columns for n in c.names()]
        if len(set(self._names)) != len(self._names):
            raise ValueError("recorder columns have duplicate names")
        self._slices = []
        k = 0
        for c in self.columns:
            self._slices.append(slice(k, k + c.width))
            k += c.width
        self.data = np.full((int(n_rows), k), np.nan)
        self._plan = [(c.get, c.source, c.width) for c in self.columns]
        self.n = 0

    @property
    def names(self) -> list[str]:
        return list(self._names)

    def append(self, *sources: object) -> None:
        """One row: each column's getter applied to its source (``sources[column.source]``)."""
        if self.n >= len(self.data):  # grow by half rather than fail: nothing computed is lost
            extra = np.full((max(1, len(self.data) // 2), self.data.shape[1]), np.nan)
            self.data = np.vstack([self.data, extra])
        row = self.data[self.n]
        # The values side by side in a list, then into the row at once (a numpy slice
        # assignment per column costs more than the getters): the same conversions as
        # assigning each (None is NaN, a flag 0 or 1); on a width mismatch, column by column,
        # which raises numpy's error.
        vals: list = []
        fits = True
        for get, src, width in self._plan:
            v = get(sources[src])
            if type(v) is np.ndarray:
                fits = fits and v.size == width
                vals.extend(v.ravel().tolist())
            elif width == 1:
                vals.append(v)
            else:
                v = list(v)
                fits = fits and len(v) == width
                vals.extend(v)
        if fits:
            row[:] = vals
        else:
            for c, sl in zip(self.columns, self._slices, strict=True):
                row[sl] = c.get(sources[c.source])
        self.n += 1

    def table(self) -> dict[str, np.ndarray]:
        """Columns so far, each in its declared type (a copy: the recorder may go on)."""
        d = self.data[: self.n]
        out = {}
        k = 0
        for c in self.columns:
            dtype = DTYPES[c.dtype]
            for name in c.names():
                out[name] = d[:, k].astype(dtype) if dtype is not np.float64 else d[:, k].copy()
                k += 1
        return out

    def docs(self) -> dict[str, str]:
        return {n: c.doc for c in self.columns for n in c.names()}

    def units(self) -> dict[str, str]:
        return {n: c.unit for c in self.columns for n in c.names()}

    def write_parquet(self, path: str | Path, metadata: dict | None = None) -> Path:
        import pyarrow as pa
        import pyarrow.parquet as pq

        path = Path(path)
        tbl = pa.table(self.table())
        meta = {b"units": json.dumps(self.units()).encode()}
        if metadata:
            meta[b"run"] = json.dumps(metadata, default=str).encode()
        tbl = tbl.replace_schema_metadata(meta)
        pq.write_table(tbl, path)
        return path


def read_record(path: str | Path) -> tuple[dict[str, np.ndarray], dict[str, str]]:
    """A record written by :meth:`Recorder.write_parquet`: columns and their units."""
    import pyarrow.parquet as pq

    tbl = pq.read_table(path)
    meta = tbl.schema.metadata or {}
    units = json.loads(meta.get(b"units", b"{}"))
    return {n: tbl.column(n).to_numpy() for n in tbl.column_names}, units
