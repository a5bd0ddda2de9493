"""The neural edge extractor: labelling rule, training, shipped weights and the `mlp` plugin."""

from __future__ import annotations

import json

import numpy as np
import pytest

from mlauvv.backends.binary import all_patterns, binarise, edge_label, window_codes
from mlauvv.backends.mlp import EdgeMLP, train_edge_mlp
from mlauvv.backends.weights import default_network, load_network, save_network
from mlauvv.errors import ConfigError, InputError, ModelFileError
from mlauvv.framework.core.registry import registries


def test_labelling_rule_marks_centre_on_region_boundary():
    pats = all_patterns()
    lab = edge_label(pats)
    assert lab.sum() == 240  # 256 foreground centres minus 16 with all 4-neighbours set
    assert lab[0] == 0 and lab[511] == 0  # uniform windows are not edges
    half_plane = np.array([[1, 1, 0, 1, 1, 0, 1, 1, 0]])  # vertical boundary right of centre
    assert edge_label(half_plane)[0] == 1
    background_centre = np.array([[1, 1, 1, 1, 0, 1, 1, 1, 1]])
    assert edge_label(background_centre)[0] == 0


def test_pattern_rows_follow_the_code_convention():
    pats = all_patterns()
    assert pats.shape == (512, 9)
    assert pats[256].tolist() == [1, 0, 0, 0, 0, 0, 0, 0, 0]  # top-left is the MSB
    assert pats[1].tolist() == [0, 0, 0, 0, 0, 0, 0, 0, 1]


def test_window_codes_replicate_the_border():
    binary = np.ones((3, 4), np.uint8)
    codes = window_codes(binary)
    assert codes.dtype == np.uint16 and codes.shape == (3, 4)
    assert (codes == 511).all()  # a uniform region stays uniform up to the border
    one = np.zeros((3, 3), np.uint8)
    one[0, 0] = 1
    # top-left pixel: out-of-image neighbours repeat it, so its window is 1 1 0 / 1 1 0 / 0 0 0
    assert window_codes(one)[0, 0] == 0b110_110_000


def test_region_touching_the_border_gets_no_artificial_frame():
    img = np.zeros((10, 10), np.uint8)
    img[:, :5] = 255  # left half bright, touching three borders
    edges = registries().edges.create("mlp").extract(img)
    expected = np.zeros_like(edges)
    expected[:, 4] = 1  # only the true boundary column
    assert np.array_equal(edges, expected)


def test_binarise_is_strictly_above_threshold_and_constant_image_has_no_edges():
    img = np.array([[10, 20], [30, 40]], np.uint8)
    assert binarise(img, 20).tolist() == [[0, 0], [1, 1]]
    flat = np.full((5, 5), 77, np.uint8)
    assert len(np.unique(binarise(flat))) == 1
    assert registries().edges.create("mlp").extract(flat).sum() == 0


def test_training_with_paper_parameters_reaches_all_512_patterns():
    res = train_edge_mlp(rng=np.random.default_rng(3), hidden=18, learning_rate=0.73, momentum=0.85)
    assert res.accuracy == 1.0
    assert res.network.n_hidden == 18 and res.network.activation == "tanh"


def test_shipped_weights_are_the_paper_topology_and_classify_every_pattern():
    net = default_network()
    assert (net.n_inputs, net.n_hidden, net.activation) == (9, 18, "tanh")
    assert net.meta["momentum"] == 0.85 and net.meta["learning_rate"] == 0.73
    assert np.array_equal(net.classify(all_patterns()), edge_label(all_patterns()))


def test_weights_round_trip_and_corrupt_files_are_refused(tmp_path):
    net = default_network()
    path = save_network(net, tmp_path / "w.json")
    back = load_network(path)
    assert np.array_equal(back.w1, net.w1) and back.b2 == net.b2
    doc = json.loads(path.read_text())
    doc["w1"] = doc["w1"][:8]
    (tmp_path / "bad.json").write_text(json.dumps(doc))
    with pytest.raises(ModelFileError, match="bad.json"):
        load_network(tmp_path / "bad.json")
    (tmp_path / "trunc.json").write_text(path.read_text()[:100])
    with pytest.raises(ModelFileError, match="trunc.json"):
        load_network(tmp_path / "trunc.json")


def test_network_with_wrong_input_count_is_refused(tmp_path):
    rng = np.random.default_rng(0)
    net = EdgeMLP(w1=rng.normal(size=(8, 4)), b1=np.zeros(4), w2=np.ones(4), b2=0.0)
    with pytest.raises(InputError, match="exactly 9"):
        net.require_binary_window()
    path = save_network(net, tmp_path / "eight.json")
    extractor = registries().edges.create("mlp", weights=str(path))
    with pytest.raises(InputError, match="exactly 9"):
        extractor.extract(np.zeros((8, 8), np.uint8))


def test_mlp_extractor_traces_the_boundary_of_a_bright_square():
    img = np.zeros((20, 20), np.uint8)
    img[5:15, 5:15] = 200
    edges = registries().edges.create("mlp").extract(img)
    expected = np.zeros_like(edges)
    expected[5:15, 5:15] = 1
    expected[6:14, 6:14] = 0
    assert np.array_equal(edges, expected)


def test_bad_threshold_is_a_config_error():
    with pytest.raises(ConfigError):
        registries().edges.create("mlp", threshold=300).extract(np.zeros((4, 4), np.uint8))


def test_train_command_writes_a_loadable_file(tmp_path, capsys):
    from mlauvv.cli import main

    out = tmp_path / "net.json"
    assert main(["mlp", "train", "--out", str(out), "--seed", "1", "--hidden", "6"]) == 0
    net = load_network(out)
    assert net.n_hidden == 6 and net.meta["seed"] == 1
