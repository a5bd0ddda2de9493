"""Real data: two consecutive Brighton frames as motion stereo with the GPS baseline.

An honest check, not a benchmark: the only truth is the GPS relative altitude (~40 m above the
take-off point), and the intrinsics are nominal. Skips without ``/work/shared/data``.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from mcap.reader import make_reader

from mlauvv.cli import main

PAIR = ("DJI_0033.JPG", "DJI_0034.JPG")  # strip 3, 13.5 m apart at ~40 m


@pytest.fixture(scope="module")
def pair_folder(data_dir, tmp_path_factory):
    src = data_dir / "brighton"
    if not (src / "frames_gps.csv").is_file():
        pytest.skip("Brighton data not found")
    lines = (src / "frames_gps.csv").read_text().splitlines()
    keep = [lines[0]] + [ln for ln in lines[1:] if ln.split(",")[0] in PAIR]
    folder = tmp_path_factory.mktemp("brighton_pair")
    (folder / "frames_gps.csv").write_text("\n".join(keep) + "\n")
    (folder / "frames").mkdir()
    for name in PAIR:  # links, not copies: the data stays where it is
        (folder / "frames" / name).symlink_to(src / "frames_2000" / name)
    return folder


def test_land_on_a_brighton_pair_rectified_with_the_gps_baseline_finds_the_ground(
    pair_folder, tmp_path
):
    out = tmp_path / "brighton.mcap"
    assert main(["land", str(pair_folder), "--out", str(out)]) == 0
    with open(out, "rb") as f:
        # JSON channels only: the log also carries the left image and annotations as protobuf.
        msgs = [
            json.loads(m.data)
            for _, ch, m in make_reader(f).iter_messages()
            if ch.message_encoding == "json"
        ]
    (d,) = [m for m in msgs if "height_m" in m]
    assert d["valid"], d["reason"]
    assert d["baseline_m"] == pytest.approx(13.45, abs=0.3)  # GPS distance of the exposures
    assert d["truth_height_m"] == pytest.approx(40.0, abs=0.5)
    # Within 10 % of the GPS relative altitude (which is itself only take-off relative).
    assert abs(d["height_error_m"]) < 4.0
    assert np.isfinite(d["ed_m"]) and d["n_inliers"] >= 6
