"""How far a heading search may place a frame from the prediction: the prediction's sigma and
the fix's own floor from an unmodelled tilt, which grows with altitude."""

from __future__ import annotations

import json
import math

import pytest

from mlauvv.cli import main
from mlauvv.framework.navigation.windows import FIX_TILT_DEG, reach_sigma


def test_the_reach_grows_with_altitude_and_never_below_the_predictions_sigma():
    assert reach_sigma(5.0, 0.0) == pytest.approx(5.0)
    assert reach_sigma(5.0, float("nan")) == pytest.approx(5.0)
    at_600 = reach_sigma(5.0, 600.0)
    assert at_600 == pytest.approx(math.hypot(5.0, 600.0 * math.tan(math.radians(FIX_TILT_DEG))))
    assert at_600 > 20.0 and reach_sigma(5.0, 60.0) < 6.0
    assert reach_sigma(50.0, 600.0) >= 50.0


def test_a_high_naip_flight_keeps_its_heading_from_the_first_fix(data_dir, tmp_path, capsys):
    # NAIP 2010 frames over the 2020 reference at 600 m, seed 80: with the prediction's 5 m as
    # the only reach, the first heading search kept a peak 36 deg off and the flight was lost.
    naip = data_dir / "naip"
    out = tmp_path / "f"
    assert main(["flight", "render", "--world", str(naip / "m_4709963_se_14_1_20100629.tif"),
                 "--reference", str(naip / "m_4709963_se_14_1_20200831.tif"), "--altitude",
                 "600", "--seed", "80", "-n", "150", "--out", str(out)]) == 0  # fmt: skip
    capsys.readouterr()
    assert main(["fly", str(out / "flight.toml"), "--particles", "500", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    fused = doc["table3"][-1]
    vo = next(r for r in doc["table3"] if r["estimator"] == "VO alone")
    assert fused["max_m"] < 60.0, fused  # lost: 1,673 m (30 m here)
    assert vo["mean_m"] < 100.0, vo  # VO is turned by the heading state (lost: 856 m)
