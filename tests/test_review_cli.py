"""User's-eye review of the CLI: bad input gives one error line naming the culprit and exit code 2,
never a traceback."""

from __future__ import annotations

import pytest

from mlauvv.cli import main


def run(capsys, *args: str) -> tuple[int, str, str]:
    code = main([str(a) for a in args])
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def one_error_line(err: str, culprit: str) -> None:
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1, err
    assert lines[0].startswith("error:"), err
    assert culprit in lines[0], err
    assert "Traceback" not in err


@pytest.fixture
def blocker(tmp_path):
    """A plain file where an output folder would have to be."""
    f = tmp_path / "a-file"
    f.write_text("not a folder\n")
    return f


def test_output_under_a_file_is_one_line(capsys, blocker):
    code, _, err = run(
        capsys, "flight", "render", "--out", blocker / "f", "--preset", "small", "-n", "2"
    )
    assert code == 2
    one_error_line(err, str(blocker))


def test_lut_export_into_a_file_path_is_one_line(capsys, blocker):
    code, _, err = run(capsys, "lut", "export", "--verilog", blocker / "v")
    assert code == 2
    one_error_line(err, str(blocker))


def test_malformed_dask_scheduler_address(capsys):
    pytest.importorskip("dask.distributed")
    code, _, err = run(
        capsys, "evaluate", "synthetic:0:small:2", "-p", "none+canny+ncc", "--scheduler", "foo"
    )
    assert code == 2
    assert "Traceback" not in err
    assert err.strip().splitlines()[-1].startswith("error:")
    assert "'foo'" in err
