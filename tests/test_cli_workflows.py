"""The workflow commands (awareness.cli.WORKFLOWS) reach their packages from ``awareness``:
each is listed in the help, and a bad input exits 2 with a message naming it."""

from __future__ import annotations

import pytest

from awareness.cli import WORKFLOWS, main


def test_every_workflow_is_a_command(capsys):
    with pytest.raises(SystemExit) as done:
        main(["--help"])
    assert done.value.code == 0
    out = capsys.readouterr().out
    for name in WORKFLOWS:
        assert name in out


def test_report_of_a_directory_that_is_not_a_campaign(tmp_path, capsys):
    assert main(["report", str(tmp_path / "nothing")]) == 2
    assert "not a campaign directory" in capsys.readouterr().err


def test_propagate_refuses_an_unknown_chain(capsys):
    with pytest.raises(SystemExit) as done:
        main(["propagate", "nope"])
    assert done.value.code == 2
    assert "invalid choice: 'nope'" in capsys.readouterr().err
