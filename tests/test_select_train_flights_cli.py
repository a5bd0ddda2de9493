"""``mlauvv train --table T1.csv,T2.csv`` on two flights, then ``mlauvv fly`` a third with it.

The command-line twin of ``test_select_fly_robust.py``: tables made by ``mlauvv evaluate`` and
features by ``mlauvv features`` beside them, one selector trained on both flights (validation
holds out a whole flight), the model file loads, and ``fly --selector`` uses it on a third flight.
"""

from __future__ import annotations

import json
import shutil

import numpy as np
import pandas as pd
import pytest
from mcap.reader import make_reader

from mlauvv.cli import main
from mlauvv.selectors.multiflight import split_flights
from mlauvv.selectors.persistence import load_model

CANDIDATES = "none+canny+ncc,gauss+none+gradorient"
SPEC = "stats8+lock"


def _run(args, capsys):
    rc = main([str(a) for a in args])
    out = capsys.readouterr()
    return rc, out.out, out.err


@pytest.fixture(scope="module")
def flight_tables(tmp_path_factory):
    root = tmp_path_factory.mktemp("flights")
    paths = []
    for seed in (1, 2):
        t = root / f"seed{seed}.csv"
        src = f"synthetic:{seed}:small:8"
        assert main(["evaluate", src, "-p", CANDIDATES, "--workers", "1", "--out", str(t)]) == 0
        feats = root / f"seed{seed}.features.csv"  # found beside the table by 'train'
        assert main(["features", src, "--features", SPEC, "--out", str(feats)]) == 0
        paths.append(t)
    return paths


@pytest.fixture(scope="module")
def model_file(flight_tables, tmp_path_factory):
    out = tmp_path_factory.mktemp("model") / "m.json"
    t1, t2 = flight_tables
    args = ["train", "--table", f"{t1},{t2}", "--features", SPEC, "--target", "frame",
            "--criteria", "error=1,time_ms=0.5", "--param", "max_iter=200", "--out", out]  # fmt: skip
    assert main([str(a) for a in args]) == 0
    return out


def test_model_trained_on_two_flights_loads(model_file, flight_tables, capsys):
    m = load_model(model_file)
    assert sorted(m.pipelines) == sorted(CANDIDATES.split(","))
    assert m.feature_spec == SPEC and m.feature_names[-2:] == ["selfmatch_x", "selfmatch_y"]
    # A repeated --table is the same training set as a comma-separated one.
    t1, t2 = flight_tables
    again = model_file.with_name("again.json")
    rc, text, err = _run(["train", "--table", t1, "--table", t2, "--features", SPEC,
                          "--target", "frame", "--criteria", "error=1,time_ms=0.5",
                          "--param", "max_iter=200", "--out", again], capsys)  # fmt: skip
    assert rc == 0, err
    assert "1 held-out flight(s)" in text and "8/8" in text  # 8 frames trained, 8 validated
    assert json.loads(again.read_text())["state"] == json.loads(model_file.read_text())["state"]


def test_fly_a_third_flight_with_the_model(model_file, tmp_path, capsys):
    run = tmp_path / "run.mcap"
    rc, _, err = _run(["fly", "synthetic:3:small:8", "--selector", model_file,
                       "--particles", "200", "--out", run], capsys)  # fmt: skip
    assert rc == 0, err
    with open(run, "rb") as fh:
        reader = make_reader(fh)
        decisions = [
            json.loads(m.data) for _s, _c, m in reader.iter_messages(topics=["/selector/decision"])
        ]
    assert len(decisions) == 8
    assert {d["pipeline"] for d in decisions} <= set(CANDIDATES.split(","))


def test_tables_with_other_candidates_are_one_clear_line(flight_tables, tmp_path, capsys):
    t1, t2 = flight_tables
    df = pd.read_csv(t2)
    df["pipeline"] = df["pipeline"].replace("none+canny+ncc", "none+none+ncc")
    other = tmp_path / "other.csv"
    df.to_csv(other, index=False)
    shutil.copy(t2.with_name("seed2.features.csv"), tmp_path / "other.features.csv")
    rc, _, err = _run(["train", "--table", f"{t1},{other}", "--features", SPEC,
                       "--out", tmp_path / "m.json"], capsys)  # fmt: skip
    assert rc == 2
    assert len(err.strip().splitlines()) == 1
    assert str(other) in err and "none+none+ncc" in err and "same pipelines" in err
    assert not (tmp_path / "m.json").exists()


def test_split_by_flight_never_splits_a_flight():
    groups = np.array(["a"] * 5 + ["b"] * 3 + ["c"] * 4, dtype=object)
    for seed in range(5):
        tr, va = split_flights(groups, val=0.3, rng=np.random.default_rng(seed))
        assert not set(groups[tr]) & set(groups[va])
        assert len(set(groups[va])) == 1 and len(tr) + len(va) == len(groups)


def test_cv_folds_are_flights(flight_tables, tmp_path, capsys):
    t1, t2 = flight_tables
    t3 = tmp_path / "seed4.csv"
    src = "synthetic:4:small:8"
    assert main(["evaluate", src, "-p", CANDIDATES, "--workers", "1", "--out", str(t3)]) == 0
    feats = tmp_path / "seed4.features.csv"
    assert main(["features", src, "--features", SPEC, "--out", str(feats)]) == 0
    base = ["train", "--table", f"{t1},{t2},{t3}", "--features", SPEC, "--target", "frame",
            "--param", "max_iter=200", "--val", "0.3"]  # fmt: skip
    rc, text, err = _run([*base, "--cv", 2, "--out", tmp_path / "m.json"], capsys)
    assert rc == 0, err
    assert "2-fold CV hit ratio" in text and "16/8" in text  # two flights trained, one held out
    rc, _, err = _run([*base, "--cv", 3, "--out", tmp_path / "m3.json"], capsys)
    assert rc == 2 and "need 2 <= K <= 2 training flights" in err
