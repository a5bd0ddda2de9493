"""`mlauvv fly`: Table 3 on a flight, the trajectory plot and the MCAP run log."""

from __future__ import annotations

import json

import pytest
from mcap.reader import make_reader

from mlauvv.cli import main
from mlauvv.cli.fly_cmd import make_chooser
from mlauvv.errors import ConfigError
from mlauvv.framework.navigation.navigator import FixedChooser

FLIGHT = "synthetic:1:small:20"


def test_fly_prints_table3_writes_a_plot_and_an_mcap_that_the_reader_opens(tmp_path, capsys):
    run = tmp_path / "run.mcap"
    assert main(["fly", FLIGHT, "--particles", "300", "--out", str(run)]) == 0
    text = capsys.readouterr().out
    for row in ("VO alone", "CV alone", "nextpf q=1 (re-fused)", "nextpf q=2.57"):
        assert row in text
    assert "frames/s" in text and "real-time factor" in text
    assert run.with_suffix(".png").stat().st_size > 10_000
    with open(run, "rb") as fh:
        reader = make_reader(fh)
        summary = reader.get_summary()
        topics = {c.topic for c in summary.channels.values()}
        assert {"/camera/image", "/measurement/fix", "/measurement/vo"} <= topics
        md = {m.name: m.metadata for m in reader.iter_metadata()}
        fixes = [m for _s, c, m in reader.iter_messages(topics=["/measurement/fix"])]
    assert "mlauvv" in md
    assert json.loads(md["mlauvv"]["seed"]) == 0
    assert len(fixes) == 20
    # Log time is frame time: the small preset's frames are 1 s apart from t = 0.
    assert [m.log_time for m in fixes[:3]] == [0, 1_000_000_000, 2_000_000_000]


def test_single_best_is_chosen_on_a_training_table(tmp_path):
    from mlauvv.datasets.flightsource import parse_flight_source
    from mlauvv.framework.evaluation.evaluate import evaluate_flight

    table = evaluate_flight(
        parse_flight_source("synthetic:0:small:8"),
        ["none+canny+ncc", "none+sobel+ncc"],
        n_workers=1,
    )
    path = table.save_csv(tmp_path / "t.csv")
    chooser = make_chooser("single-best", path)
    assert isinstance(chooser, FixedChooser)
    assert chooser.pipeline in ("none+canny+ncc", "none+sobel+ncc")


@pytest.mark.parametrize(
    ("argv", "culprit"),
    [
        (["--selector", "single-best"], "needs --table"),
        (["--selector", "no-such-model.json"], "no-such-model.json"),
        (["--selector", "none+nosuchedge+ncc"], "nosuchedge"),
        (["--vo", "nosuchvo"], "nosuchvo"),
        (["--q", "3.5"], "q"),
        (["--particles", "1"], "n_particles"),
        (["--nav-param", "nosuch=1"], "nosuch: no such navigator parameter"),
        (["--nav-param", "coast_frames=2.5"], "coast_frames=2.5: expected an integer"),
        (["--nav-param", "recover_heading_with_priors=3"], "expected true or false"),
        (["--nav-param", "heading_prior_sigma_deg=5"], "given by its own option"),
        (["--nav-param", "init_sigma_m=-1"], "init_sigma_m must be positive"),
        (["--nav-param", "coast_frames"], "expected NAME=VALUE"),
    ],
)
def test_bad_options_give_one_message_naming_the_culprit(argv, culprit, capsys):
    assert main(["fly", "synthetic:1:small:3", *argv]) == 2
    err = capsys.readouterr().err
    assert culprit in err and "Traceback" not in err


def test_a_missing_flight_folder_is_named(tmp_path, capsys):
    assert main(["fly", str(tmp_path / "nowhere")]) == 2
    assert "nowhere" in capsys.readouterr().err


def test_make_chooser_defaults_to_a_fixed_pipeline():
    chooser = make_chooser(None)
    assert isinstance(chooser, FixedChooser) and chooser.pipeline.count("+") == 2
    with pytest.raises(ConfigError):
        make_chooser("not-a-file-nor-a-pipeline")


def test_vo_parameters_reach_the_plugin_and_bad_ones_are_named(capsys):
    from mlauvv.cli.options import parse_params

    assert parse_params(["min_inliers=8", "ratio=0.7", "model=homography"], "--vo-param") == {
        "min_inliers": 8,
        "ratio": 0.7,
        "model": "homography",
    }
    assert main(["fly", "synthetic:1:small:3", "--vo-param", "no_such_param=1"]) == 2
    assert "no_such_param" in capsys.readouterr().err
    assert main(["fly", "synthetic:1:small:3", "--vo-param", "oops"]) == 2
    assert "NAME=VALUE" in capsys.readouterr().err


def test_a_flight_without_reference_is_refused_naming_it(tmp_path, capsys):
    from mlauvv.datasets.folder import write_flight_folder
    from mlauvv.datasets.synthetic import render_flight
    from mlauvv.framework.core.types import Flight

    fl = render_flight(seed=0, preset="small", n_frames=3)
    bare = Flight(fl.records, fl._loader, None, name="no-reference")
    write_flight_folder(bare, tmp_path / "f")
    assert main(["fly", str(tmp_path / "f")]) == 2
    err = capsys.readouterr().err
    assert "no-reference" in err and "no reference map" in err


def test_reasons_without_a_fix_are_counted_by_kind_not_by_their_numbers():
    from mlauvv.framework.navigation.fly import reason_kind

    a = "footprint 912 x 730 m (turned to 33.5 deg) larger than the window: no fix"
    b = "footprint 915 x 731 m (turned to 34.1 deg) larger than the window: no fix"
    assert (
        reason_kind(a)
        == reason_kind(b)
        == "footprint # x # m (turned to # deg) larger than the window"
    )
    assert reason_kind("gated: innovation 1.2e3 > 13.8") == "gated"
    assert reason_kind("too few inliers") == "too few inliers"


def test_navigator_parameters_reach_the_loop_typed():
    from mlauvv.framework.navigation.config import navigator_config

    cfg = navigator_config(
        {"recover_heading_with_priors": True, "coast_frames": 5, "relocalize_after": "none",
         "reloc_min_margin": 0},
        window_m=None,
    )  # fmt: skip
    assert cfg.recover_heading_with_priors is True and cfg.coast_frames == 5
    assert cfg.relocalize_after is None and cfg.window_m is None
    assert cfg.reloc_min_margin == 0.0 and isinstance(cfg.reloc_min_margin, float)


def test_fly_takes_navigator_parameters(capsys):
    argv = ["fly", "synthetic:1:small:6", "--nav-param", "recover_heading_with_priors=true",
            "--nav-param", "relocalize_after=none", "--json"]  # fmt: skip
    assert main(argv) == 0
    assert json.loads(capsys.readouterr().out)["frames"] == 6
