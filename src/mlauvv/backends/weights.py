"""Versioned JSON files for edge MLP weights (no pickle), and the weights shipped in the package.

Format (``format = "mlauvv-edge-mlp"``, ``version = 1``)::

    {"format": "mlauvv-edge-mlp", "version": 1, "inputs": 9, "hidden": 18,
     "activation": "tanh", "input_encoding": "bit*2-1", "output": "tanh, edge iff > 0",
     "w1": [[...18 floats] x 9], "b1": [18 floats], "w2": [18 floats], "b2": float,
     "meta": {training parameters, accuracy, labelling rule, seed}}

Every field is checked on load; a bad file raises :class:`ModelFileError` naming the file.
"""

from __future__ import annotations

import json
from functools import lru_cache
from importlib import resources
from pathlib import Path

import numpy as np

from mlauvv.backends.mlp import ACTIVATIONS, EdgeMLP
from mlauvv.errors import InputError, ModelFileError

FORMAT = "mlauvv-edge-mlp"
VERSION = 1
SHIPPED = "edge_mlp.json"


def network_to_dict(net: EdgeMLP) -> dict:
    return {
        "format": FORMAT,
        "version": VERSION,
        "inputs": net.n_inputs,
        "hidden": net.n_hidden,
        "activation": net.activation,
        "input_encoding": "bit*2-1",
        "output": "tanh, edge iff > 0",
        "w1": net.w1.tolist(),
        "b1": net.b1.tolist(),
        "w2": net.w2.tolist(),
        "b2": net.b2,
        "meta": net.meta,
    }


def network_from_dict(doc: object, *, source: str = "<dict>") -> EdgeMLP:
    """Validate a parsed weights document and build the network."""
    if not isinstance(doc, dict):
        raise ModelFileError(f"{source}: not an edge MLP weights file (top level is not an object)")
    if doc.get("format") != FORMAT:
        raise ModelFileError(f"{source}: format {doc.get('format')!r} is not {FORMAT!r}")
    if doc.get("version") != VERSION:
        raise ModelFileError(f"{source}: unsupported version {doc.get('version')!r}")
    missing = [
        k for k in ("inputs", "hidden", "activation", "w1", "b1", "w2", "b2") if k not in doc
    ]
    if missing:
        raise ModelFileError(f"{source}: missing fields {missing}")
    if doc["activation"] not in ACTIVATIONS:
        raise ModelFileError(f"{source}: unknown activation {doc['activation']!r}")
    try:
        w1 = np.asarray(doc["w1"], dtype=np.float64)
        b1 = np.asarray(doc["b1"], dtype=np.float64)
        w2 = np.asarray(doc["w2"], dtype=np.float64)
        b2 = float(doc["b2"])
    except (TypeError, ValueError) as exc:
        raise ModelFileError(f"{source}: weights are not numeric arrays: {exc}") from exc
    if w1.shape != (doc["inputs"], doc["hidden"]):
        raise ModelFileError(
            f"{source}: w1 has shape {w1.shape}, header says ({doc['inputs']}, {doc['hidden']})"
        )
    try:
        return EdgeMLP(
            w1=w1,
            b1=b1,
            w2=w2,
            b2=b2,
            activation=doc["activation"],
            meta=dict(doc.get("meta") or {}),
        )
    except InputError as exc:
        raise ModelFileError(f"{source}: {exc}") from exc


def save_network(net: EdgeMLP, path: str | Path) -> Path:
    """Write ``net`` as a weights JSON file; returns the path."""
    from mlauvv.framework.core.safeio import atomic_path

    path = Path(path)
    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps(network_to_dict(net), indent=1) + "\n", encoding="utf-8")
    return path


def load_network(path: str | Path) -> EdgeMLP:
    """Read and validate a weights JSON file."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise ModelFileError(f"{path}: cannot read edge MLP weights: {exc}", path=path) from exc
    from mlauvv.framework.core.validate import loads_json

    try:
        doc = loads_json(text, where=f"{path}", error=ModelFileError, max_bytes=64 * 2**20)
    except ModelFileError as exc:
        raise ModelFileError(f"{exc} (edge MLP weights; truncated?)", path=path) from None
    return network_from_dict(doc, source=str(path))


def shipped_weights_path() -> Path:
    """Path of the weights file that ships with the package."""
    return Path(str(resources.files("mlauvv.backends") / "data" / SHIPPED))


@lru_cache(maxsize=1)
def _shipped() -> EdgeMLP:
    return load_network(shipped_weights_path())


def default_network() -> EdgeMLP:
    """The shipped 9-18-1 tanh edge network (loaded once per process)."""
    return _shipped()
