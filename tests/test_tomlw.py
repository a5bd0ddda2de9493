"""Manifests written as TOML read back equal, numpy values included, None left out."""

from __future__ import annotations

import math
import tomllib

import numpy as np
import pytest

from mlauvv.datasets import tomlw
from mlauvv.errors import InputError


def test_round_trip_of_what_manifests_hold():
    doc = {
        "name": 'seneca "north" ü',
        "n": np.int64(3),
        "gsd": 0.1 + 0.2,
        "missing": None,
        "flags": [True, False],
        "camera": {"fx": np.float32(480.5), "size": np.array([360, 288]), "note": None},
        "deep": {"a": {"b": float("inf")}},
        "bad": float("nan"),
    }
    back = tomllib.loads(tomlw.dumps(doc))
    assert back["name"] == doc["name"] and back["n"] == 3 and back["gsd"] == 0.1 + 0.2
    assert "missing" not in back and "note" not in back["camera"]
    assert back["camera"] == {"fx": 480.5, "size": [360, 288]}
    assert back["deep"]["a"]["b"] == math.inf and math.isnan(back["bad"])


def test_a_value_toml_cannot_hold_is_named():
    with pytest.raises(InputError, match=r"camera\.model: cannot write a object"):
        tomlw.dumps({"camera": {"model": object()}})
