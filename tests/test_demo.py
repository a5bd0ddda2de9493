"""`mlauvv demo`: the whole workflow on the synthetic world, end to end (small preset here)."""

from __future__ import annotations

from mcap.reader import make_reader

from mlauvv.cli import main
from mlauvv.selectors.persistence import load_model


def test_the_demo_evaluates_trains_judges_and_flies(tmp_path, capsys):
    argv = ["demo", "--preset", "small", "--stride", "2", "--frames", "16", "--out", str(tmp_path)]
    assert main(argv) == 0
    text = capsys.readouterr().out
    for heading in ("Accumulated error (m) per land-cover class", "Table 2", "Table 3", "VO alone"):
        assert heading in text
    assert "demo finished" in text
    model = load_model(tmp_path / "selector.json")
    assert len(model.pipelines) == 9
    with open(tmp_path / "run.mcap", "rb") as fh:
        fixes = list(make_reader(fh).iter_messages(topics=["/measurement/fix"]))
    assert len(fixes) == 16
    assert (tmp_path / "run.png").stat().st_size > 0
