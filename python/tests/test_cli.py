"""Smoke tests of the robodiag-train console script."""

from robodiag_train import cli


def test_help_without_command_returns_zero(capsys):
    assert cli.main([]) == 0
    assert "robodiag-train" in capsys.readouterr().out
