"""The 512-entry look-up table: compiler, CPU back end and LUT files.

Any trained 9-input binary-window network compiles to a table ``lut[code]`` in {0, 1} for the
512 window codes (code convention in :mod:`mlauvv.backends.binary`). On a CPU the whole edge
map is then one vectorised window-code computation plus one ``np.take``.

LUT file format (``.mem``): optional ``//`` comment lines, then exactly 512 lines each ``0`` or
``1``, line ``i`` being the entry of code ``i``. Verilog's ``$readmemb`` reads the same file.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from mlauvv.backends.binary import N_PATTERNS, all_patterns, window_codes
from mlauvv.backends.mlp import EdgeMLP
from mlauvv.errors import InputError, ModelFileError


def compile_lut(net: EdgeMLP) -> np.ndarray:
    """Evaluate ``net`` on the 512 windows -> ``(512,)`` uint8 table in {0, 1}.

    Raises :class:`InputError` for a network that does not take the 9 binary window inputs.
    """
    net.require_binary_window()
    return net.classify(all_patterns())


def check_lut(lut: np.ndarray, *, source: str = "LUT") -> np.ndarray:
    """Refuse anything but 512 entries of 0/1; returns a contiguous uint8 copy."""
    arr = np.asarray(lut)
    if arr.shape != (N_PATTERNS,):
        raise InputError(f"{source}: a window LUT has {N_PATTERNS} entries, got shape {arr.shape}")
    if not np.isin(arr, (0, 1)).all():
        raise InputError(f"{source}: LUT entries must be 0 or 1")
    return np.ascontiguousarray(arr, dtype=np.uint8)


def apply_lut(binary: np.ndarray, lut: np.ndarray) -> np.ndarray:
    """Edge map by table look-up: ``(H, W)`` uint8 {0,1} -> ``(H, W)`` uint8 {0,1}."""
    return np.take(lut, window_codes(binary))


def save_lut(lut: np.ndarray, path: str | Path, *, comment: str = "") -> Path:
    """Write a LUT as a ``$readmemb``-compatible ``.mem`` file (512 lines of 0/1)."""
    table = check_lut(lut)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    head = [f"// {line}" for line in comment.splitlines() if line.strip()]
    head.append("// mlauvv edge LUT: line i = edge bit of 3x3 window code i (top-left = MSB)")
    path.write_text("\n".join([*head, *map(str, table.tolist())]) + "\n", encoding="ascii")
    return path


def load_lut(path: str | Path) -> np.ndarray:
    """Read a ``.mem`` LUT file; a wrong length or a bad entry raises :class:`ModelFileError`."""
    path = Path(path)
    try:
        text = path.read_text(encoding="ascii")
    except (OSError, UnicodeDecodeError) as exc:
        raise ModelFileError(f"{path}: cannot read LUT file: {exc}", path=path) from exc
    entries: list[int] = []
    for lineno, raw in enumerate(text.splitlines(), start=1):
        line = raw.split("//", 1)[0].strip()
        if not line:
            continue
        if line not in ("0", "1"):
            raise ModelFileError(
                f"{path}, line {lineno}: LUT entry {line!r} is not 0 or 1", path=path
            )
        entries.append(int(line))
    if len(entries) != N_PATTERNS:
        raise ModelFileError(
            f"{path}: a window LUT has {N_PATTERNS} entries, file has {len(entries)}", path=path
        )
    return np.asarray(entries, dtype=np.uint8)
