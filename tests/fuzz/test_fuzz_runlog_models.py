"""Run logs (MCAP bytes, message JSON, metadata) and selector model files."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from hypothesis import given
from hypothesis import strategies as st

from fuzz.conftest import outcome
from fuzz.strategies import JSON_VALUES, mutated_bytes, mutated_json
from mlauvv.framework.runlog import topics as T
from mlauvv.framework.runlog.reader import read_run
from mlauvv.selectors.persistence import load_model
from recording_helpers import fly_and_record, line_flight
from test_runlog_validation import rewrite

JSON_TOPICS = [t.topic for t in T.JSON_TOPICS]


@pytest.fixture(scope="module")
def run_file(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("run") / "run.mcap"
    fly_and_record(path, line_flight(5), max_particles=3)
    return path


def test_mutated_run_log_bytes(run_file, tmp_path, fuzz_settings):
    good = run_file.read_bytes()
    p = tmp_path / "bad.mcap"

    @fuzz_settings
    @given(mutated_bytes(good, max_ops=6))
    def run(data):
        p.write_bytes(data)
        outcome("run log", lambda: read_run(p))

    run()


def test_mutated_run_log_messages(run_file, tmp_path, fuzz_settings):
    p = tmp_path / "bad.mcap"

    @fuzz_settings
    @given(st.data())
    def run(data):
        topic = data.draw(st.sampled_from(JSON_TOPICS))
        seq = data.draw(st.integers(0, 4))

        def edit(t, m):
            if t == topic and m.get("seq") == seq:
                return data.draw(mutated_json(m))
            return m

        rewrite(run_file, p, message=edit)
        outcome("run log", lambda: read_run(p))

    run()


def test_mutated_run_log_metadata(run_file, tmp_path, fuzz_settings):
    p = tmp_path / "bad.mcap"
    keys = st.sampled_from(
        [
            "seed",
            "fuser",
            "vo",
            "navigator",
            "init_sigma_m",
            "chooser",
            "flight",
            "local_origin",
            "versions",
            "version",
            "format",
            "x",
        ]
    )

    @fuzz_settings
    @given(st.data(), st.booleans())
    def run(data, rehash):
        def edit(md):
            md = dict(md)
            k = data.draw(keys)
            if k in md and k not in ("version", "format") and data.draw(st.booleans()):
                md[k] = json.dumps(data.draw(mutated_json(json.loads(md[k]))))
            elif data.draw(st.booleans()):
                md[k] = json.dumps(data.draw(JSON_VALUES))
            else:
                md[k] = data.draw(st.text(max_size=20))
            return md

        rewrite(run_file, p, metadata=edit, rehash=rehash)
        outcome("run log", lambda: read_run(p))

    run()


@pytest.fixture(scope="module")
def model_file(tmp_path_factory) -> Path:
    from mlauvv.selectors.evaluation import fit_selector
    from mlauvv.selectors.persistence import SelectorModel, save_model
    from mlauvv.selectors.targets import SelectionData, make_targets
    from selection_helpers import make_problem

    table, feats = make_problem(8, seed=1)
    d = SelectionData.from_table(table).with_features(feats)
    y, cmap = make_targets(d, "class")
    sel = fit_selector("mlp", d, y, params={"max_iter": 50})
    model = SelectorModel(
        selector_name="mlp", selector=sel, pipelines=list(d.pipelines), feature_spec="stats8",
        feature_names=list(d.feature_names), target="class", class_map=cmap,
        criteria=d.criteria.to_dict(),
    )  # fmt: skip
    return save_model(model, tmp_path_factory.mktemp("model") / "m.json")


def test_mutated_model_files(model_file, tmp_path, fuzz_settings):
    doc = json.loads(model_file.read_text())
    good = model_file.read_bytes()
    p = tmp_path / "m.json"

    @fuzz_settings
    @given(st.data())
    def run(data):
        if data.draw(st.booleans()):
            p.write_text(json.dumps(data.draw(mutated_json(doc, max_ops=4))))
        else:
            p.write_bytes(data.draw(mutated_bytes(good)))
        outcome("model file", lambda: load_model(p))

    run()
