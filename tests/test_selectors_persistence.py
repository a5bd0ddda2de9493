"""Selector model files: versioned JSON, rebuilt from plain numbers, never pickle.

A corrupt, truncated or foreign file is a ModelFileError naming the file; a crafted file (a
pickle, an NPZ holding an object array, JSON with a __reduce__-like payload) never runs code.
"""

from __future__ import annotations

import io
import json
import pickle
import zipfile

import numpy as np
import pytest

from mlauvv.errors import ModelFileError
from mlauvv.selectors.evaluation import fit_selector
from mlauvv.selectors.persistence import SelectorModel, load_model, load_selector, save_model
from mlauvv.selectors.targets import SelectionData, make_targets
from selection_helpers import make_problem

SELECTORS = ["mlp", "bayes-net", "single-best", "oracle", "random"]
FAST = {"mlp": {"max_iter": 300}, "bayes-net": {"generations": 5, "population": 8}}


@pytest.fixture(scope="module")
def data():
    table, feats = make_problem(12, seed=2)
    d = SelectionData.from_table(table).with_features(feats)
    y, cmap = make_targets(d, "class")
    return d, y, cmap


def _model(name, data):
    d, y, cmap = data
    sel = fit_selector(name, d, y, params=FAST.get(name))
    return SelectorModel(
        selector_name=name, selector=sel, pipelines=list(d.pipelines), feature_spec="stats8",
        feature_names=list(d.feature_names), target="class", class_map=cmap,
        criteria=d.criteria.to_dict(),
    )  # fmt: skip


@pytest.fixture(scope="module")
def saved(data, tmp_path_factory):
    out = {}
    for name in ("mlp", "bayes-net"):
        out[name] = save_model(_model(name, data), tmp_path_factory.mktemp(name) / "m.json")
    return out


@pytest.mark.parametrize("name", SELECTORS)
def test_round_trip_gives_identical_predictions(name, data, tmp_path):
    d, _, cmap = data
    model = _model(name, data)
    path = save_model(model, tmp_path / "model.json")
    back = load_model(path)
    assert back.selector_name == name and back.pipelines == list(d.pipelines)
    assert back.class_map == cmap and back.feature_names == list(d.feature_names)
    if name == "oracle":
        kw = {"costs": d.cost}
        np.testing.assert_array_equal(
            back.selector.predict(d.X, **kw), model.selector.predict(d.X, **kw)
        )
    else:
        np.testing.assert_array_equal(back.predict(d.X), model.predict(d.X))
        np.testing.assert_allclose(
            back.selector.predict_proba(d.X), model.selector.predict_proba(d.X), rtol=1e-12
        )
    doc = json.loads(path.read_text())
    assert doc["format"] == "mlauvv-selector" and doc["version"] == 1


def test_an_mlp_trained_where_one_pipeline_always_wins_round_trips(data, tmp_path):
    # A time weight that the cheapest pipeline wins on every frame leaves one class.
    d, y, cmap = data
    one = np.full_like(y, y[0])
    sel = fit_selector("mlp", d, one, params=FAST["mlp"])
    assert sel.predict_proba(d.X).shape == (len(d.X), 1)
    model = SelectorModel(
        selector_name="mlp", selector=sel, pipelines=list(d.pipelines), feature_spec="stats8",
        feature_names=list(d.feature_names), target="class", class_map=cmap,
        criteria=d.criteria.to_dict(),
    )  # fmt: skip
    back = load_model(save_model(model, tmp_path / "one.json"))
    np.testing.assert_array_equal(back.predict(d.X), model.predict(d.X))
    np.testing.assert_array_equal(back.selector.predict_proba(d.X), np.ones((len(d.X), 1)))


def test_load_selector_is_what_the_navigator_needs(saved, data):
    d, _, _ = data
    sel = load_selector(saved["mlp"])
    assert sel.pipelines_ == list(d.pipelines)
    assert sel.feature_names_ == list(d.feature_names) and sel.feature_spec_ == "stats8"
    assert sel.features_.feature_names == sel.feature_names_
    frame = (np.arange(288 * 360) % 251).astype(np.uint8).reshape(288, 360)
    x = sel.features_.extract(frame)
    assert sel.predict(x[None, :])[0] in sel.pipelines_
    assert sel.predict_proba(x[None, :]).shape == (1, len(sel.classes_))
    assert sel.target_ == "class" and sel.class_map_ is not None


@pytest.mark.parametrize("name", ["mlp", "bayes-net"])
def test_navigator_chooser_runs_a_loaded_model(saved, name):
    from types import SimpleNamespace

    from mlauvv.framework.navigation.navigator import SelectorChooser

    chooser = SelectorChooser.from_model(load_model(saved[name]))
    frame = SimpleNamespace(gray=(np.arange(288 * 360) % 199).astype(np.uint8).reshape(288, 360))
    choice = chooser.choose(frame)
    assert choice.pipeline in chooser.candidates
    assert choice.feature_names[0] == "mean" and choice.features.shape == (8,)
    assert sum(choice.probabilities.values()) == pytest.approx(1.0)


def test_bayes_net_file_holds_structure_bins_and_cpds(saved):
    doc = json.loads(saved["bayes-net"].read_text())
    state = doc["state"]
    assert {"edges", "bin_edges", "cpds", "cards"} <= set(state)
    assert set(state["cpds"]) == {f"x{i}" for i in range(8)} | {"target"}


def test_mlp_file_holds_weights_and_scaler(saved):
    state = json.loads(saved["mlp"].read_text())["state"]
    assert len(state["coefs"]) == 2 and len(state["coefs"][0][0]) == 21
    assert len(state["scaler_mean"]) == 8


# -- corrupt, truncated, foreign -------------------------------------------------------------
def test_truncated_file(saved, tmp_path):
    raw = saved["mlp"].read_bytes()
    p = tmp_path / "cut.json"
    p.write_bytes(raw[: len(raw) // 2])
    with pytest.raises(ModelFileError, match=r"cut\.json.*truncated"):
        load_model(p)


@pytest.mark.parametrize(
    "content,match",
    [
        (b"", "not valid JSON"),
        (b"\x89PNG\r\n\x1a\n\x00\x00", "not valid JSON"),
        (b"[1, 2, 3]", "not an mlauvv selector model"),
        (b'{"format": "something-else", "version": 1}', "not an mlauvv selector model"),
        (b'{"format": "mlauvv-selector", "version": 99}', "unsupported version 99"),
    ],
)
def test_foreign_files(tmp_path, content, match):
    p = tmp_path / "foreign.json"
    p.write_bytes(content)
    with pytest.raises(ModelFileError, match=match):
        load_model(p)


def _edit(path, tmp_path, fn):
    doc = json.loads(path.read_text())
    fn(doc)
    out = tmp_path / "edited.json"
    out.write_text(json.dumps(doc))
    return out


@pytest.mark.parametrize(
    "edit,match",
    [
        (lambda d: d["state"]["coefs"][0].pop(), "layer 0"),
        (lambda d: d["state"].update(scaler_scale=[0.0] * 8), "positive scales"),
        (lambda d: d["state"].update(coefs="weights"), "coefs"),
        (lambda d: d.update(selector="no-such-selector"), "no-such-selector"),
        (lambda d: d.update(target="pixel"), "'target'"),
        (lambda d: d["features"].update(names=["a", "b"]), "features"),
        (lambda d: d["features"].update(spec="nope"), "nope"),
        (
            lambda d: d.update(pipelines=["average+mlp+ncc"], class_map=None),
            "not among the model's pipelines",
        ),
    ],
)
def test_inconsistent_mlp_content(saved, tmp_path, edit, match):
    with pytest.raises(ModelFileError, match=match):
        load_model(_edit(saved["mlp"], tmp_path, edit))


@pytest.mark.parametrize(
    "edit,match",
    [
        (lambda d: d["state"]["edges"].extend([["x0", "target"], ["target", "x0"]]), "cycle"),
        (lambda d: d["state"]["edges"].append(["x0", "nobody"]), "known nodes"),
        (lambda d: d["state"]["cpds"]["target"].update(values=[0.5]), "distribution"),
        (lambda d: d["state"].update(bin_edges=[[2.0, 1.0]] * 8), "increase strictly"),
    ],
)
def test_inconsistent_bayes_net_content(saved, tmp_path, edit, match):
    with pytest.raises(ModelFileError, match=match):
        load_model(_edit(saved["bayes-net"], tmp_path, edit))


def test_model_with_unregistered_pipeline_names_is_refused(saved, tmp_path):
    def rename(doc):
        doc["pipelines"][0] = "average+teleport+ncc"
        doc["class_map"] = None

    with pytest.raises(ModelFileError, match="average\\+teleport\\+ncc.*cannot run"):
        load_model(_edit(saved["mlp"], tmp_path, rename))


# -- crafted files never execute code ---------------------------------------------------------
class _Payload:
    """Unpickling this would create ``marker`` (what an attacker's payload would do)."""

    def __init__(self, marker):
        self.marker = marker

    def __reduce__(self):
        return (open, (str(self.marker), "w"))


def test_pickle_file_is_refused_and_not_run(tmp_path):
    marker = tmp_path / "pwned"
    p = tmp_path / "model.json"
    p.write_bytes(pickle.dumps(_Payload(marker)))
    with pytest.raises(ModelFileError, match="pickles are never loaded"):
        load_model(p)
    assert not marker.exists()


def test_npz_with_object_array_is_refused_and_not_run(tmp_path):
    marker = tmp_path / "pwned"
    buf = io.BytesIO()
    np.savez(buf, weights=np.array([_Payload(marker)], dtype=object))
    p = tmp_path / "model.npz"
    p.write_bytes(buf.getvalue())
    assert zipfile.is_zipfile(p)
    with pytest.raises(ModelFileError):
        load_model(p)
    assert not marker.exists()


def test_json_with_reduce_like_payload_is_refused_and_not_run(saved, tmp_path):
    marker = tmp_path / "pwned"
    payload = {"__reduce__": ["builtins.open", [str(marker), "w"]], "py/object": "os.system"}

    def inject(doc):
        doc["state"]["coefs"] = payload
        doc["params"]["hidden"] = {"py/reduce": [{"py/function": "os.system"}, ["touch x"]]}

    with pytest.raises(ModelFileError):
        load_model(_edit(saved["mlp"], tmp_path, inject))

    def as_selector(doc):
        doc["selector"] = "os.system"

    with pytest.raises(ModelFileError, match="os.system"):
        load_model(_edit(saved["mlp"], tmp_path, as_selector))
    assert not marker.exists()


def test_missing_file(tmp_path):
    with pytest.raises(ModelFileError, match="cannot read"):
        load_model(tmp_path / "absent.json")
