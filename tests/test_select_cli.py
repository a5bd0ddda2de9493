"""``mlauvv features``, ``train``, ``select-eval`` and ``export-aslib`` from the command line."""

from __future__ import annotations

import json

import pandas as pd
import pytest

from mlauvv.cli import main
from mlauvv.selectors.featuretable import read_feature_table
from mlauvv.selectors.persistence import load_selector
from selection_helpers import make_problem

QUICK = ["--param", "max_iter=200"]


@pytest.fixture(scope="module")
def tables(tmp_path_factory):
    root = tmp_path_factory.mktemp("sel")
    table, feats = make_problem(12, seed=3)
    t = root / "perf.csv"
    table.to_csv(t, index=False)
    feats.to_csv(root / "perf.features.csv", index=False)  # found beside the table
    vt, vf = make_problem(6, seed=8)
    v = root / "val.csv"
    vt.to_csv(v, index=False)
    vf.to_csv(root / "val.features.csv", index=False)
    return t, v


def _run(args, capsys):
    rc = main([str(a) for a in args])
    out = capsys.readouterr()
    return rc, out.out, out.err


@pytest.mark.parametrize(
    "selector,target,extra",
    [
        ("mlp", "class", ["--split", "0.5", "--cv", "3"]),
        ("bayes-net", "frame", ["--split", "0.3", "--param", "generations=5"]),
    ],
)
def test_train_writes_a_seeded_loadable_model(tables, tmp_path, capsys, selector, target, extra):
    table, _ = tables
    outs = []
    for k in range(2 if selector == "bayes-net" else 1):
        out = tmp_path / f"m{k}.json"
        args = ["train", "--table", table, "--selector", selector, "--target", target,
                "--seed", "5", "--out", out, *extra]  # fmt: skip
        if selector == "mlp":
            args += QUICK
        rc, text, err = _run(args, capsys)
        assert rc == 0, err
        assert "hit ratio" in text and "closed gap" in text
        outs.append(out)
    if "--cv" in extra:
        assert "3-fold CV hit ratio" in text
    sel = load_selector(outs[0])
    assert sel.target_ == target and len(sel.pipelines_) == 3
    assert sel.feature_names_[:2] == ["mean", "std"]
    if len(outs) == 2:
        a, b = (json.loads(p.read_text()) for p in outs)
        assert a["state"] == b["state"]  # same seed, same model


def test_select_eval_prints_tables_2_and_3(tables, tmp_path, capsys):
    table, _ = tables
    js = tmp_path / "rep.json"
    rc, text, err = _run(
        ["select-eval", "--table", table, "--selectors", "mlp", "--splits", "0.3,0.5",
         "--json", js],
        capsys,
    )  # fmt: skip
    assert rc == 0, err
    assert "Table 2: hit ratio" in text and "Table 3: accumulated error" in text
    for word in ("single-best", "oracle", "random", "SBS", "VBS", "adaptive / single-best"):
        assert word in text
    rep = json.loads(js.read_text())
    assert rep["splits"] == [0.3, 0.5]
    assert {r["selector"] for r in rep["results"]} == {"mlp", "single-best", "oracle", "random"}


def test_select_eval_across_flights(tables, capsys):
    table, val = tables
    rc, text, err = _run(
        ["select-eval", "--table", table, "--val-table", val, "--selectors", "bayes-net",
         "--splits", "0.7", "--criteria", "error=1,time_ms=0.05"],
        capsys,
    )  # fmt: skip
    assert rc == 0, err
    assert "on 24 validation frames" in " ".join(text.split())


def test_export_aslib(tables, tmp_path, capsys):
    table, _ = tables
    rc, _, err = _run(["export-aslib", table, tmp_path / "scen", "--folds", "4"], capsys)
    assert rc == 0, err
    assert {p.name for p in (tmp_path / "scen").iterdir()} == {
        "description.txt", "algorithm_runs.arff", "feature_values.arff", "cv.arff",
        "feature_runstatus.arff", "feature_costs.arff", "readme.txt",
    }  # fmt: skip
    assert (
        "performance_type:\n- solution_quality" in (tmp_path / "scen/description.txt").read_text()
    )
    # The exported scenario goes through select-eval --aslib (the field's fold evaluation).
    rc, text, err = _run(
        ["select-eval", "--aslib", tmp_path / "scen", "--selectors", "knn",
         "--json", tmp_path / "r.json"], capsys,
    )  # fmt: skip
    assert rc == 0, err
    doc = json.loads((tmp_path / "r.json").read_text())
    assert doc["n_folds"] == 4 and set(doc["selectors"]) == {"knn", "single-best", "oracle"}
    assert doc["selectors"]["oracle"]["closed_gap"] == pytest.approx(1.0)
    assert "closed gap" in text


def test_select_eval_needs_exactly_one_source(tables, tmp_path, capsys):
    table, _ = tables
    rc, _, err = _run(["select-eval", "--table", table, "--aslib", tmp_path], capsys)
    assert rc == 2 and "exactly one of --table, --aslib, --flights" in err
    rc, _, err = _run(["select-eval", "--aslib", tmp_path / "nope"], capsys)
    assert rc == 2 and "no such folder" in err


def test_select_eval_flights_one_fold_per_flight(tables, tmp_path, capsys):
    a, b = tables
    rc, text, err = _run(
        ["select-eval", "--flights", f"{a},{b}", "--selectors", "knn,regression-rf",
         "--json", tmp_path / "f.json"], capsys,
    )  # fmt: skip
    assert rc == 0, err
    doc = json.loads((tmp_path / "f.json").read_text())
    assert doc["n_folds"] == 2 and "error_m" in doc["selectors"]["knn"]["extras"]
    assert "accumulated error / best fixed" in " ".join(text.split())


def test_features_command_on_a_synthetic_flight(tmp_path, capsys):
    out = tmp_path / "f.csv"
    rc, _, err = _run(["features", "synthetic:0:small:3", "--out", out], capsys)
    assert rc == 0, err
    df = read_feature_table(out, ["mean", "std", "entropy", "max", "min", "range",
                                  "canny_pct", "sobel_pct"])  # fmt: skip
    assert df["frame"].tolist() == [0, 1, 2]
    assert list(df.columns[:3]) == ["frame", "frame_name", "label"] and df["label"].all()


# -- bad input: one line on stderr, exit code 2 ------------------------------------------------
def test_missing_features_is_a_clear_error(tmp_path, capsys):
    table, _ = make_problem(3)
    t = tmp_path / "alone.csv"
    table.to_csv(t, index=False)
    rc, _, err = _run(["train", "--table", t, "--out", tmp_path / "m.json"], capsys)
    assert rc == 2 and "no features" in err and "alone.features.csv" in err


@pytest.mark.parametrize(
    "args,match",
    [
        (["--selector", "svm"], "svm"),
        (["--criteria", "speed=2"], "criteria"),
        (["--target", "pixel"], "unknown target"),
        (["--split", "0.9"], "split"),
        (["--cv", "1"], "--cv 1"),
        (["--selector", "oracle"], "cannot be deployed"),
    ],
)
def test_bad_train_options(tables, tmp_path, capsys, args, match):
    table, _ = tables
    rc, _, err = _run(["train", "--table", table, "--out", tmp_path / "m.json", *args], capsys)
    assert rc == 2 and match in err


def test_incomplete_and_empty_tables(tables, tmp_path, capsys):
    table, _ = tables
    df = pd.read_csv(table)
    cut = tmp_path / "cut.csv"
    df.drop(index=[0]).to_csv(cut, index=False)
    pd.read_csv(table.with_name("perf.features.csv")).to_csv(
        tmp_path / "cut.features.csv", index=False
    )
    rc, _, err = _run(["train", "--table", cut, "--out", tmp_path / "m.json"], capsys)
    assert rc == 2 and "lack some pipeline" in err
    rc, _, err = _run(["train", "--table", cut, "--drop-incomplete", "--out",
                       tmp_path / "m.json", *QUICK], capsys)  # fmt: skip
    assert rc == 0, err
    empty = tmp_path / "empty.csv"
    df.iloc[:0].to_csv(empty, index=False)
    rc, _, err = _run(["select-eval", "--table", empty], capsys)
    assert rc == 2 and "empty" in err


def test_select_eval_keeps_an_existing_json_without_force(tables, tmp_path, capsys):
    table, _ = tables
    js = tmp_path / "old.json"
    js.write_text("keep me")
    args = ["select-eval", "--table", table, "--selectors", "mlp", "--splits", "0.5", "--json", js]
    rc, _, err = _run(args, capsys)
    assert rc == 2 and "--force" in err and str(js) in err
    assert js.read_text() == "keep me"
    rc, _, err = _run([*args, "--force"], capsys)
    assert rc == 0, err
    assert json.loads(js.read_text())["splits"] == [0.5]


def _strict_json(path):
    """Parse as strict JSON: a bare NaN or Infinity (which jq and browsers refuse) fails."""

    def refuse(token):
        raise AssertionError(f"{path.name}: non-standard JSON token {token}")

    return json.loads(path.read_text(), parse_constant=refuse)


def test_select_eval_json_is_strict_where_the_gap_is_undefined(tmp_path, capsys):
    # One pipeline best on every frame: SBS == VBS, so each closed gap is undefined (NaN).
    paths = []
    for k, seed in enumerate((3, 8)):
        table, feats = make_problem(6, seed=seed)
        table.loc[table["pipeline"] == "gauss+sobel+ncc", "error_m"] = 0.0
        paths.append(tmp_path / f"t{k}.csv")
        table.to_csv(paths[-1], index=False)
        feats.to_csv(tmp_path / f"t{k}.features.csv", index=False)
    js = tmp_path / "f.json"
    rc, _, err = _run(
        ["select-eval", "--flights", f"{paths[0]},{paths[1]}", "--selectors", "knn",
         "--json", js], capsys,
    )  # fmt: skip
    assert rc == 0, err
    doc = _strict_json(js)
    assert doc["schema"] == "mlauvv.select-eval/1"
    assert doc["selectors"]["knn"]["closed_gap"] is None  # NaN written as null
    js2 = tmp_path / "t.json"
    rc, _, err = _run(
        ["select-eval", "--table", paths[0], "--selectors", "mlp", "--splits", "0.5",
         "--json", js2], capsys,
    )  # fmt: skip
    assert rc == 0, err
    doc = _strict_json(js2)
    assert doc["schema"] == "mlauvv.select-eval-table/1"
    assert any(r["closed_gap"] is None for r in doc["results"])
