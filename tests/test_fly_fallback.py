"""A fallback schedule in flight (`mlauvv fly --selector A,B`): B runs on a frame only when A's
fix is refused or missing, and the log names the pipeline whose fix the frame used."""

from __future__ import annotations

import pytest

from cli_helpers import one_error_line
from mlauvv.cli import main
from mlauvv.cli.fly_cmd import make_chooser
from mlauvv.framework.navigation.navigator import FallbackChooser
from mlauvv.framework.runlog.reader import read_run

FLIGHT = "synthetic:0:default:60"
CHEAP, ROBUST = "none+canny+ncc", "gauss+none+gradorient"  # canny fails on smooth fields


def _fly(tmp_path, selector, name):
    run = tmp_path / f"{name}.mcap"
    assert main(["fly", FLIGHT, "--particles", "300", "--selector", selector,
                 "--out", str(run)]) == 0  # fmt: skip
    return list(read_run(run).steps())


@pytest.fixture(scope="module")
def flown(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("fallback")
    return _fly(tmp, CHEAP, "cheap"), _fly(tmp, f"{CHEAP},{ROBUST}", "fallback")


def test_the_next_pipeline_runs_only_where_the_first_fix_is_refused(flown):
    alone, fallback = flown
    used = [s.choice.pipeline for s in fallback]
    assert set(used) == {CHEAP, ROBUST}  # the cheap chain holds on some frames, not all
    # A frame that kept the first pipeline kept it because its fix was valid.
    assert all(s.fix.valid for s in fallback if s.choice.pipeline == CHEAP)
    # Where the first pipeline's own fix was refused alone, the schedule got more fixes.
    assert sum(s.fix.valid for s in fallback) > sum(s.fix.valid for s in alone)


def test_the_fix_logged_is_the_pipeline_named(flown):
    _, fallback = flown
    for s in fallback:
        assert s.fix.source == s.choice.pipeline, (s.frame, s.fix.source, s.choice.pipeline)


def test_make_chooser_reads_a_schedule():
    chooser = make_chooser(f"{CHEAP}, {ROBUST}")
    assert isinstance(chooser, FallbackChooser)
    assert chooser.candidates == [CHEAP, ROBUST]


@pytest.mark.parametrize(
    "selector,culprit",
    [
        (f"{CHEAP},single-best", "fallback schedule"),
        (f"{CHEAP},{CHEAP}", "fallback schedule"),
        (f"{CHEAP},nope+none+ncc", "nope"),
    ],
)
def test_a_bad_schedule_is_one_line(selector, culprit, capsys):
    line = one_error_line(capsys, ["fly", "synthetic:0:small:3", "--selector", selector])
    assert culprit in line
