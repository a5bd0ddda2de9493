"""Hypothesis strategies: byte-level mutations of a valid file and value-level edits of JSON."""

from __future__ import annotations

from typing import Any

from hypothesis import strategies as st

# Values a fuzzer likes: boundaries, wrong types, huge magnitudes, odd text.
NASTY_NUMBERS = st.sampled_from(
    [0, -1, 1, 2**31, 2**63, 2**64 + 1, 10**12, 3e7, 1e308, -1e308, 1e-320, 0.5, -0.0]
)
NASTY_TEXT = st.sampled_from(
    ["", "x", "noon", ".", "1.2.3", "nan", "inf", "-inf", "1e999", "\x00", "é", "[]", "{}",
     "2024-06-10T09:30:00+02:00", "2024-06-10T09:30:00", "EPSG:32617", "not a crs at all"]
)  # fmt: skip
SCALARS = st.one_of(
    st.none(), st.booleans(), NASTY_NUMBERS, st.integers(), st.floats(allow_nan=False),
    NASTY_TEXT, st.text(max_size=12),
)  # fmt: skip
JSON_VALUES = st.recursive(
    SCALARS,
    lambda inner: st.one_of(
        st.lists(inner, max_size=4), st.dictionaries(st.text(max_size=8), inner, max_size=4)
    ),
    max_leaves=12,
)


@st.composite
def mutated_bytes(draw, data: bytes, *, max_ops: int = 4) -> bytes:
    """``data`` after a few flips, overwrites, cuts, insertions or deletions."""
    b = bytearray(data)
    for _ in range(draw(st.integers(1, max_ops))):
        op = draw(st.sampled_from(["flip", "set", "cut", "insert", "delete", "zero"]))
        if not b:
            b = bytearray(draw(st.binary(max_size=16)))
            continue
        i = draw(st.integers(0, len(b) - 1))
        if op == "flip":
            b[i] ^= 1 << draw(st.integers(0, 7))
        elif op == "set":
            b[i] = draw(st.integers(0, 255))
        elif op == "cut":
            del b[i:]
        elif op == "insert":
            b[i:i] = draw(st.binary(min_size=1, max_size=16))
        elif op == "delete":
            del b[i : i + draw(st.integers(1, 64))]
        else:
            n = draw(st.integers(1, 64))
            b[i : i + n] = bytes(len(b[i : i + n]))
    return bytes(b)


def _paths(doc: Any, prefix: tuple = ()) -> list[tuple]:
    out = [prefix]
    if isinstance(doc, dict):
        for k, v in doc.items():
            out += _paths(v, (*prefix, k))
    elif isinstance(doc, list):
        for i, v in enumerate(doc[:6]):
            out += _paths(v, (*prefix, i))
    return out


@st.composite
def mutated_json(draw, doc: Any, *, max_ops: int = 3) -> Any:
    """``doc`` with a few values replaced by nasty ones, keys dropped or added."""
    import copy

    doc = copy.deepcopy(doc)
    for _ in range(draw(st.integers(1, max_ops))):
        paths = _paths(doc)
        path = draw(st.sampled_from(paths))
        op = draw(st.sampled_from(["replace", "drop", "add", "deepen"]))
        if not path:
            if op == "replace":
                doc = draw(JSON_VALUES)
            continue
        parent = doc
        for k in path[:-1]:
            parent = parent[k]
        key = path[-1]
        if op == "replace":
            parent[key] = draw(JSON_VALUES)
        elif op == "drop":
            del parent[key]
        elif op == "deepen":
            parent[key] = [parent[key]] if draw(st.booleans()) else {"x": parent[key]}
        elif isinstance(parent, dict):
            parent[draw(st.text(max_size=8))] = draw(JSON_VALUES)
    return doc
