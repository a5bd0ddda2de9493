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


# --- options that were accepted and then failed on every frame, or silently ---------------------

FLY = "synthetic:1:small:3"


@pytest.mark.parametrize(
    ("options", "culprit"),
    [
        (["--vo-param", "min_inliers=abc"], "min_inliers"),
        (["--vo-param", "min_inliers=2"], "min_inliers"),
        (["--gate-chi2", "-1"], "--gate-chi2"),
        (["--gate-chi2", "nan"], "--gate-chi2"),
        (["--min-confidence", "nan"], "min_confidence"),
        (["--plot", "trajectory.txt"], "trajectory.txt"),
    ],
)
def test_fly_refuses_a_bad_option_instead_of_flying_with_it(capsys, tmp_path, options, culprit):
    out = tmp_path / "run.mcap"
    code, _, err = run(capsys, "fly", FLY, "--out", out, *options)
    assert code == 2
    one_error_line(err, culprit)
    assert not out.exists()


def test_a_flight_that_fails_part_way_leaves_no_complete_looking_run(capsys, tmp_path):
    folder = tmp_path / "flight"
    assert run(capsys, "flight", "render", "--out", folder, "--preset", "small", "-n", "6")[0] == 0
    frames = sorted((folder / "frames").glob("*.png"))
    frames[3].write_bytes(b"garbage")
    out = tmp_path / "run.mcap"
    code, _, err = run(capsys, "fly", folder, "--out", out)
    assert code == 2
    one_error_line(err, frames[3].name)
    assert not out.exists()


def test_sweep_q_checks_the_plot_suffix_first(capsys, tmp_path):
    code, _, err = run(capsys, "sweep-q", tmp_path / "missing.mcap", "--plot", tmp_path / "q.txt")
    assert code == 2
    one_error_line(err, "q.txt")


def test_select_eval_with_no_selector_is_an_error(capsys, tmp_path):
    code, _, err = run(capsys, "select-eval", "--table", tmp_path / "t.csv", "--selectors", " , ")
    assert code == 2
    one_error_line(err, "--selectors")


def test_a_number_parameter_given_text_is_a_config_error():
    from mlauvv.errors import ConfigError
    from mlauvv.framework.core.registry import registries

    with pytest.raises(ConfigError, match="min_inliers"):
        registries().vo.create("orb", min_inliers="8")
    with pytest.raises(ConfigError, match="num_disparities"):
        registries().landing.create("sgbm", num_disparities="x")
    assert registries().vo.create("orb", min_inliers=8.0).min_inliers == 8.0


def test_land_json_parameter_of_the_wrong_type_is_one_line(capsys):
    code, _, err = run(
        capsys,
        "land",
        "synthetic:seed=0,frames=2",
        "--estimator",
        "sgbm",
        "--estimator-params",
        '{"num_disparities": "x"}',
        "-q",
    )
    assert code == 2
    one_error_line(err, "num_disparities")


def test_land_with_no_usable_pair_is_an_error_and_writes_nothing(capsys, tmp_path, data_dir):
    """Seneca's frames are 24 m apart: no motion-stereo pair is left, which used to print an
    empty table with exit code 0."""
    src = data_dir / "seneca"
    folder = tmp_path / "pairs"
    (folder / "frames_900").mkdir(parents=True)
    lines = (src / "frames_gps.csv").read_text().splitlines()[:4]
    (folder / "frames_gps.csv").write_text("\n".join(lines) + "\n")
    for line in lines[1:]:
        name = line.split(",")[0]
        (folder / "frames_900" / name).symlink_to(src / "frames_900" / name)
    out = tmp_path / "land.mcap"
    code, _, err = run(capsys, "land", folder, "--out", out, "-q")
    assert code == 2
    one_error_line(err, "no frame to land on")
    assert not out.exists()


def test_flight_import_does_not_write_into_a_read_only_folder(capsys, tmp_path):
    data = tmp_path / "data"
    data.mkdir()
    data.chmod(0o555)
    try:
        code, _, err = run(capsys, "flight", "import", data)
    finally:
        data.chmod(0o755)
    assert code == 2
    one_error_line(err, "read-only")
    assert list(data.iterdir()) == []


def test_lut_study_with_an_empty_range_is_an_error(capsys):
    code, _, err = run(capsys, "lut", "study", "--min-bits", "10", "--max-bits", "3")
    assert code == 2
    one_error_line(err, "--min-bits")


def test_demo_checks_frames_before_running_any_step(capsys):
    code, out, err = run(capsys, "demo", "--preset", "small", "--frames", "0")
    assert code == 2
    one_error_line(err, "--frames")
    assert "evaluate" not in out


def test_demo_flies_a_short_preset_whole_by_default(monkeypatch, tmp_path):
    """``mlauvv demo --preset small`` used to fail at step 5: 600 frames on a 176-frame path."""
    import mlauvv.cli as cli
    from mlauvv.cli import demo_cmd

    seen = []
    monkeypatch.setattr(cli, "main", lambda argv: seen.append(argv) or 0)
    demo_cmd.demo(out=tmp_path, stride=6, frames=None, train_seed=0, fly_seed=1, preset="small")
    fly = next(a for a in seen if a[0] == "fly")
    assert fly[1] == "synthetic:1:small:48"


def test_a_truncated_run_warns_in_one_line_without_python_source(capsys, tmp_path):
    import subprocess
    import sys

    path = tmp_path / "run.mcap"
    assert run(capsys, "fly", "synthetic:1:small:24", "--out", path)[0] == 0
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(path.read_bytes()[: int(path.stat().st_size * 0.9)])
    proc = subprocess.run(
        [sys.executable, "-c", "from mlauvv.cli import run; run()", "replay", str(cut)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("warning: ") and "cut.mcap" in lines[0], lines
    assert "recovered" in lines[0] and "read_run" not in proc.stderr


def test_a_feature_table_with_nan_names_line_and_column(tmp_path):
    from mlauvv.errors import DataError
    from mlauvv.selectors.featuretable import read_feature_table

    path = tmp_path / "features.csv"
    path.write_text(
        "frame,frame_name,label,mean,std\n0,a,road,1.0,2.0\n1,b,road,nan,2.0\n2,c,road,1.0,2.0\n"
    )
    with pytest.raises(DataError, match=r"line 3, column 'mean': 'nan' is not a finite number"):
        read_feature_table(path)


def test_a_model_file_with_nan_says_so_not_truncated(tmp_path):
    from mlauvv.errors import ModelFileError
    from mlauvv.selectors.persistence import load_model

    path = tmp_path / "model.json"
    path.write_text('{"format": "mlauvv-selector", "version": 1, "state": {"w": NaN}}')
    with pytest.raises(ModelFileError, match="non-finite number NaN") as info:
        load_model(path)
    assert "truncated" not in str(info.value)


def test_error_text_in_square_brackets_is_printed_not_taken_for_markup(capsys, tmp_path):
    folder = tmp_path / "flight"
    assert run(capsys, "flight", "render", "--out", folder, "--preset", "small", "-n", "2")[0] == 0
    manifest = folder / "flight.toml"
    manifest.write_text(manifest.read_text().replace('glob = "frames/*.png"', 'glob = "x/*.png"'))
    code, _, err = run(capsys, "flight", "info", folder)
    assert code == 2
    one_error_line(err, "[frames] glob 'x/*.png'")


@pytest.mark.parametrize(
    "argv",
    [
        ["evaluate", "synthetic:0:small:2", "--seed", "-1"],
        ["fly", "synthetic:1:small:2", "--seed", "-1"],
        ["train", "--table", "t.csv", "--out", "m.json", "--seed", "-1"],
        ["select-eval", "--table", "t.csv", "--seed", "-1"],
        ["export-aslib", "t.csv", "out", "--seed", "-1"],
        ["replay", "run.mcap", "--seed", "-1"],
        ["mlp", "train", "--out", "w.json", "--seed", "-1"],
        ["mlp", "search", "--out", "w.json", "--seed", "-1"],
        ["demo", "--train-seed", "-1"],
        ["land", "synthetic:seed=-1,frames=2", "-q"],
    ],
)
def test_a_negative_seed_is_refused_without_a_traceback(capsys, argv):
    code, _, err = run(capsys, *argv)
    assert code == 2
    assert "Traceback" not in err and "seed" in err


def test_saving_a_model_onto_a_folder_is_one_line_and_leaves_no_temp_file(tmp_path):
    from mlauvv.errors import ModelFileError
    from mlauvv.selectors import persistence

    target = tmp_path / "model"
    target.mkdir()
    with pytest.raises(ModelFileError, match="is a folder"):
        persistence.save_model(None, target)  # refused before the model is looked at
    assert sorted(p.name for p in tmp_path.iterdir()) == ["model"]
