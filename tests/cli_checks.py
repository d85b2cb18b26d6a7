"""What the CLI tests share: the shortest run's flags and the one-line-error check.

Imported by the tests (``from cli_checks import ...``; pytest puts ``tests/`` on the path).
"""

from __future__ import annotations

TINY = ["--duration", "0.02", "--quiet"]


def one_line(capsys, match: str | None = None) -> str:
    """The captured stderr, asserted to be one line (no traceback) containing ``match``."""
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err, err
    if match is not None:
        assert match in lines[0], lines[0]
    return lines[0]
