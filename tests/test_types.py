"""Core types refuse inconsistent data with a message naming the culprit."""

from __future__ import annotations

import numpy as np
import pytest

from mlauvv.errors import InputError
from mlauvv.framework.core.types import (
    CameraIntrinsics,
    Flight,
    Frame,
    FrameRecord,
    Measurement,
    as_gray,
)

CAM = CameraIntrinsics(fx=500.0, fy=500.0, cx=179.5, cy=143.5, width=360, height=288)


def record(i: int = 0) -> FrameRecord:
    return FrameRecord(
        index=i, timestamp=float(i), camera=CAM, altitude=60.0, heading=0.0, name=f"f{i}"
    )


def test_camera_from_focal_length_and_sensor():
    cam = CameraIntrinsics.from_focal_mm(4.3, 6.17, 4.55, 900, 675)
    assert cam.fx == pytest.approx(4.3 / 6.17 * 900)
    assert cam.K.shape == (3, 3) and cam.K[2, 2] == 1
    assert CAM.gsd(60.0) == pytest.approx(0.12)


def test_scaled_camera_keeps_the_field_of_view():
    half = CAM.scaled(180, 144)
    assert half.fx == pytest.approx(250.0) and half.cx == pytest.approx(89.5)


@pytest.mark.parametrize("fx", [0.0, -1.0, float("nan")])
def test_camera_refuses_nonpositive_focal_length(fx):
    with pytest.raises(InputError, match="fx"):
        CameraIntrinsics(fx=fx, fy=500, cx=0, cy=0, width=10, height=10)


def test_frame_refuses_an_image_whose_size_differs_from_its_camera():
    with pytest.raises(
        InputError, match="frame 0 \\(f0\\): image is 100x50 but its camera is 360x288"
    ):
        Frame(record(), np.zeros((50, 100), np.uint8))


@pytest.mark.parametrize(
    "image", [np.zeros((288, 360), np.float32), np.zeros((288, 360, 4), np.uint8), [[0]]]
)
def test_frame_refuses_images_of_the_wrong_dtype_or_shape(image):
    with pytest.raises(InputError, match="frame 0"):
        Frame(record(), image)


def test_gray_of_bgr():
    bgr = np.zeros((4, 5, 3), np.uint8)
    bgr[..., 2] = 255
    assert as_gray(bgr).shape == (4, 5) and as_gray(bgr)[0, 0] == 76


def test_flight_reads_frames_lazily_and_one_at_a_time():
    loads: list[int] = []

    def loader(rec: FrameRecord) -> np.ndarray:
        loads.append(rec.index)
        return np.full((288, 360), rec.index, np.uint8)

    flight = Flight([record(i) for i in range(10_000)], loader, name="lazy")
    assert len(flight) == 10_000 and loads == []
    it = iter(flight)
    first = next(it)
    assert loads == [0] and first.image[0, 0] == 0
    assert flight[5].image[0, 0] == 5 and loads == [0, 5]
    sub = flight[2:4]
    assert len(sub) == 2 and [f.index for f in sub] == [2, 3]


def test_valid_measurement_with_nan_position_is_refused():
    with pytest.raises(InputError, match="'ncc'.*non-finite position"):
        Measurement(position=np.array([np.nan, 1.0]), source="ncc")


def test_invalid_measurement_needs_a_reason_and_carries_nan():
    m = Measurement.invalid("constant frame: NCC undefined", source="ncc")
    assert not m.valid and np.isnan(m.position).all() and "constant" in m.reason
    with pytest.raises(InputError, match="needs a reason"):
        Measurement(position=[np.nan, np.nan], valid=False, source="ncc")


def test_measurement_covariance_must_be_symmetric_psd():
    with pytest.raises(InputError, match="positive semi-definite"):
        Measurement(position=[0.0, 0.0], covariance=[[1.0, 0.0], [0.0, -1.0]], source="x")
    m = Measurement(position=[1.0, 2.0], covariance=np.eye(2), source="x")
    assert m.position.dtype == float and m.covariance.shape == (2, 2)
    bad = {
        "indefinite": [[1.0, 2.0], [2.0, 1.0]],
        "asymmetric": [[1.0, 0.5], [0.0, 1.0]],
        "non-finite": [[1.0, np.nan], [np.nan, 1.0]],
        "infinite": [[np.inf, 0.0], [0.0, 1.0]],
    }
    for why, cov in bad.items():
        with pytest.raises(InputError, match="positive semi-definite"):
            Measurement(position=[0.0, 0.0], covariance=cov, source=why)
    # Singular but PSD (a fix known along one axis only), and rounding-level asymmetry: fine.
    for cov in ([[1.0, 1.0], [1.0, 1.0]], [[4.0, 0.3 + 1e-15], [0.3, 2.0]], [[1e6, 0], [0, 0]]):
        Measurement(position=[0.0, 0.0], covariance=cov, source="ok")
    rng = np.random.default_rng(3)
    for _ in range(200):  # the closed form agrees with numpy's eigenvalues away from 0
        a = rng.normal(size=(2, 2)) * 10.0 ** rng.integers(-3, 4)
        cov = a @ a.T if rng.random() < 0.5 else a + a.T
        lam = np.linalg.eigvalsh(cov).min()
        if abs(lam) < 1e-9 * np.abs(cov).max():
            continue
        ok = lam > 0
        try:
            Measurement(position=[0.0, 0.0], covariance=cov, source="r")
            assert ok, cov
        except InputError:
            assert not ok, cov


def test_measurement_status_follows_valid_and_must_agree_with_it():
    from mlauvv.framework.core.types import Measurement

    ok = Measurement(np.array([1.0, 2.0]), source="p")
    assert ok.status == "ok"
    assert Measurement.invalid("no peak", source="p").status == "invalid"
    assert ok.with_(valid=False, reason="refused").status == "invalid"
    assert ok.with_(status="relocalised").status == "relocalised"
    with pytest.raises(InputError, match="status 'gated' does not fit valid=True"):
        Measurement(np.array([1.0, 2.0]), source="p", status="gated")
    with pytest.raises(InputError, match="status 'bogus'"):
        Measurement(np.array([1.0, 2.0]), source="p", status="bogus")


def test_a_logged_measurement_keeps_its_status_and_an_old_log_derives_it_from_the_reason():
    from mlauvv.framework.core.types import Measurement
    from mlauvv.framework.runlog.codec import decode_measurement, encode_measurement

    gated = Measurement(
        np.array([1.0, 2.0]), np.eye(2), valid=False, reason="far off", status="gated"
    )
    assert decode_measurement(encode_measurement(gated, 0, 0)).status == "gated"
    old = encode_measurement(gated, 0, 0)
    del old["status"]
    assert decode_measurement(old).status == "invalid"  # "far off" says nothing of a gate
    old["reason"] = "gated: innovation d2 20.1 > 13.8"
    assert decode_measurement(old).status == "gated"
    reloc = encode_measurement(Measurement(np.array([1.0, 2.0]), reason="relocalisation: x"), 0, 0)
    del reloc["status"]
    assert decode_measurement(reloc).status == "relocalised"
