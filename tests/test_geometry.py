"""One heading convention: image top points to the heading, degrees clockwise from north."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from mlauvv.errors import InputError
from mlauvv.framework.core.geometry import ground_to_image, image_to_ground, warp_north_up


@pytest.mark.parametrize(
    ("heading", "expected"),
    [(0, (0.0, 1.0)), (90, (1.0, 0.0)), (180, (0.0, -1.0)), (270, (-1.0, 0.0))],
)
def test_image_top_points_to_the_heading(heading, expected):
    de, dn = image_to_ground(0.0, -1.0, heading, 1.0)  # one pixel up the image
    assert (float(de), float(dn)) == pytest.approx(expected, abs=1e-12)


@given(
    du=st.floats(-500, 500),
    dv=st.floats(-500, 500),
    heading=st.floats(-720, 720),
    gsd=st.floats(0.01, 5),
)
def test_ground_to_image_inverts_image_to_ground(du, dv, heading, gsd):
    u, v = ground_to_image(*image_to_ground(du, dv, heading, gsd), heading, gsd)
    assert float(u) == pytest.approx(du, abs=1e-6) and float(v) == pytest.approx(dv, abs=1e-6)


@pytest.mark.parametrize("heading", [0.0, 30.0, 90.0, 200.0])
def test_north_up_warp_puts_a_marker_where_the_geometry_says(heading):
    img = np.zeros((121, 161), np.uint8)
    img[60 - 20 - 2 : 60 - 20 + 3, 80 + 30 - 2 : 80 + 30 + 3] = 255  # 30 px right, 20 px up
    warped, valid = warp_north_up(img, heading, 0.2, 0.4)
    de, dn = image_to_ground(30.0, -20.0, heading, 0.2)
    r, c = np.unravel_index(np.argmax(warped), warped.shape)
    cy, cx = (warped.shape[0] - 1) / 2, (warped.shape[1] - 1) / 2
    # north-up at 0.4 m/px: column grows east, row grows south
    assert c - cx == pytest.approx(float(de) / 0.4, abs=1.0)
    assert r - cy == pytest.approx(-float(dn) / 0.4, abs=1.0)
    assert valid.dtype == bool and valid[int(cy), int(cx)]


def test_warp_refuses_nan_heading():
    with pytest.raises(InputError, match="finite"):
        warp_north_up(np.zeros((4, 4), np.uint8), float("nan"), 0.1, 0.5)
