"""The notebooks under examples/notebooks/ execute as notebooks: each jupytext percent script is
converted to a notebook (jupytext) and run cell by cell in a real Jupyter kernel (nbclient),
at the small sizes they take from ``AWARENESS_NOTEBOOK_SIZE=small``, with matplotlib's
non-interactive backend. A cell that raises fails the test with the cell's traceback; the
notebooks assert their own claims (a consistent filter, the right component blamed, ...)."""

from __future__ import annotations

from pathlib import Path

import pytest

jupytext = pytest.importorskip("jupytext")
nbclient = pytest.importorskip("nbclient")

NOTEBOOKS = sorted((Path(__file__).resolve().parents[1] / "examples" / "notebooks").glob("*.py"))


def test_there_are_notebooks():
    assert {p.stem for p in NOTEBOOKS} == {"first_run", "tuning", "campaign", "uncertainty"}


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.stem)
def test_notebook_executes(path: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch):
    monkeypatch.setenv("AWARENESS_NOTEBOOK_SIZE", "small")
    monkeypatch.setenv("MPLBACKEND", "Agg")
    monkeypatch.setenv("AWARENESS_NOTEBOOK_OUT", str(tmp_path))
    nb = jupytext.read(path)
    assert nb.cells and any(c.cell_type == "markdown" for c in nb.cells), "explain each step"
    client = nbclient.NotebookClient(
        nb, timeout=600, kernel_name="python3", resources={"metadata": {"path": str(tmp_path)}}
    )
    client.execute()
    errors = [
        o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", ())
        if o.get("output_type") == "error"
    ]  # fmt: skip
    assert not errors
