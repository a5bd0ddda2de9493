"""``mlauvv flight render``: writes a flight folder that ``load_flight`` and ``flight info`` read
back; bad options give one clear line and exit code 2."""

from __future__ import annotations

import numpy as np
import pytest

from mlauvv.cli import main
from mlauvv.datasets import load_flight
from mlauvv.datasets.synthetic import render_flight


def run(capsys, *args) -> tuple[int, str, str]:
    code = main([str(a) for a in args])
    out = capsys.readouterr()
    return code, out.out, out.err


@pytest.fixture(scope="module")
def rendered(tmp_path_factory):
    out = tmp_path_factory.mktemp("render") / "flight"
    code = main(["flight", "render", "--out", str(out), "--preset", "small", "--frames", "6"])
    return code, out


def test_render_writes_a_folder_that_loads_back_as_the_same_flight(rendered):
    code, out = rendered
    assert code == 0 and (out / "flight.toml").is_file()
    back = load_flight(out)
    same = render_flight(seed=0, preset="small", n_frames=6)
    assert len(back) == 6 and back.crs == same.crs
    for a, b in zip(back, same, strict=True):
        assert np.array_equal(a.image, b.image)  # PNG is lossless
        assert a.label == b.label and a.heading == pytest.approx(b.heading)
        assert a.position == pytest.approx(b.position) and a.altitude == pytest.approx(b.altitude)
    assert np.array_equal(back.reference.image, same.reference.image)
    assert back.reference.transform == pytest.approx(same.reference.transform)
    assert back.metadata["seed"] == 0 and back.metadata["preset"] == "small"


def test_info_reads_the_rendered_folder(rendered, capsys):
    _, out = rendered
    code, text, err = run(capsys, "flight", "info", out)
    assert code == 0, err
    assert "6 frames readable" in text
    assert "poses inside reference" in text and "6 of 6" in text
    assert "0.5000 m/px" in text  # reference GSD


def test_render_refuses_to_overwrite_without_force(rendered, capsys):
    _, out = rendered
    code, _, err = run(capsys, "flight", "render", "--out", out, "--preset", "small", "-n", "2")
    assert code == 2 and "already holds a flight" in err and "--force" in err
    code, _, err = run(
        capsys, "flight", "render", "--out", out, "--preset", "small", "-n", "2", "--force"
    )
    assert code == 0, err
    assert len(load_flight(out)) == 2
    assert sorted(p.name for p in (out / "frames").iterdir()) == ["000000.png", "000001.png"]


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--frames", "-3"], "n_frames must be >= 1, got -3"),
        (["--frames", "0"], "n_frames must be >= 1, got 0"),
        (["--preset", "moon"], "unknown preset 'moon'; valid: default, lawnmower, small, straight"),
        (["--seed", "-1"], "seed must be a non-negative integer, got -1"),
        (["--preset", "small", "--frames", "9999"], "at most"),
        (["--preset", "small", "--format", "gif"], "unknown image format 'gif'"),
    ],
)
def test_bad_options_give_one_line_and_exit_code_2(tmp_path, capsys, args, message):
    code, _, err = run(capsys, "flight", "render", "--out", tmp_path / "f", *args)
    assert code == 2
    assert message in " ".join(err.split())
    assert err.strip().startswith("error:") and "Traceback" not in err
    assert not (tmp_path / "f" / "flight.toml").exists()


def test_help_lists_the_options(capsys):
    code, text, _ = run(capsys, "flight", "render", "--help")
    assert code == 0
    for opt in ("--out", "--seed", "--frames", "--preset", "--force"):
        assert opt in text
