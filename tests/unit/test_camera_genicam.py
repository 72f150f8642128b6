"""GenICam backend, run for real against the simulated GenTL producer of the genicam package.

``genicam/viky.cti`` lists three simulated cameras "Viky" (serials 0, 1, 2; ids
VikyTL_DEV_red/green/blue), 400x400 RGBa8 at 20 fps by default: a white image with a
bouncing ball of the camera's colour. It has no trigger features and no buffer timestamps
(so the backend stamps with host receive time); its node map has Width/Height (100..800),
PixelFormat (RGBa8, Mono8) and AcquisitionFrameRate (1..200 Hz).
"""
import _ctypes
import importlib.util
import pathlib
import signal
import time

import numpy as np
import pytest
from genicam import gentl
from hypothesis import given, settings, strategies as st

from dhc_hardware.camera.genicam import (DeviceClock, GenICamStereoCapture, PIXEL_FORMATS,
                                         _device_stamp_ns, buffer_to_array, check_producer,
                                         list_devices, pair_frames)
from dhc_hardware.errors import (CameraError, CaptureTimeoutError, HardwareConfigError,
                                 NoCameraError, NoProducerError)

VIKY = pathlib.Path(importlib.util.find_spec("genicam").submodule_search_locations[0]) / "viky.cti"
# Viky cameras are free-running and mutually unsynchronized at 20 fps: a pair within half
# a period (25 ms) always exists, so 50 ms never rejects one.
LOOSE_SKEW_S = 0.05


@pytest.fixture
def cti():
    assert VIKY.is_file(), f"the genicam package should ship {VIKY}"
    return str(VIKY)


def _capture(cti, left="0", right="1", **kwargs):
    kwargs.setdefault("max_skew_s", LOOSE_SKEW_S)
    kwargs.setdefault("timeout_s", 2.0)
    return GenICamStereoCapture(cti, left, right, **kwargs)


# ---------------------------------------------------------------------- discovery
def test_list_devices_by_serial(cti):
    devices = list_devices(cti)
    assert [d["serial_number"] for d in devices] == ["0", "1", "2"]
    assert {d["model"] for d in devices} == {"Viky"}
    assert [d["id"] for d in devices] == ["VikyTL_DEV_red", "VikyTL_DEV_green", "VikyTL_DEV_blue"]


def test_unknown_serial_lists_the_serials_found(cti):
    with pytest.raises(NoCameraError, match=r"serial\(s\) 7 not found.*\['0', '1', '2'\]"):
        _capture(cti, "0", "7").open()
    with _capture(cti, "0", "1") as cap:  # nothing was left acquired
        assert cap.grab().left.shape == (400, 400, 3)


def test_pair_is_found_by_serial_in_either_order(cti):
    """Camera 2 is the blue one, camera 0 the red one: the images prove who is who."""
    with _capture(cti, "2", "0") as cap:
        frame = cap.grab()
    colours = [set(map(tuple, np.unique(img.reshape(-1, 3), axis=0))) - {(255, 255, 255)}
               for img in (frame.left, frame.right)]
    assert colours == [{(255, 0, 0)}, {(0, 0, 255)}]  # BGR: blue left, red right
    assert (frame.meta["left_serial"], frame.meta["right_serial"]) == ("2", "0")


# ---------------------------------------------------------------------- streaming
def test_pair_started_together_and_frames(cti):
    previous_sigint = signal.getsignal(signal.SIGINT)
    with _capture(cti) as cap:
        assert cap.is_open
        assert all(ia.is_acquiring() for ia in cap._acquirers)
        # harvesters installs a SIGINT handler per acquirer; the caller's must survive.
        assert signal.getsignal(signal.SIGINT) is previous_sigint
        frames = [cap.grab() for _ in range(4)]
    for i, f in enumerate(frames):
        assert f.sequence == i
        for img, colour in ((f.left, (0, 0, 255)), (f.right, (0, 255, 0))):
            assert img.shape == (400, 400, 3) and img.dtype == np.uint8
            assert img.flags.c_contiguous and img.flags.writeable
            # RGBa8 -> BGR: the red camera's ball is (0, 0, 255), the green one's (0, 255, 0).
            assert set(map(tuple, np.unique(img.reshape(-1, 3), axis=0))) == {colour, (255,) * 3}
        assert f.skew_ns <= LOOSE_SKEW_S * 1e9
        assert f.meta["clock"] == "host" and f.meta["pixel_format"] == "RGBa8"
        # under load one camera's host stamp can lag by more than max_skew: that pair is skipped
        # (counted), never returned; the returned ones are within the skew (above)
        assert isinstance(f.meta["skipped_pairs"], int) and f.meta["skipped_pairs"] >= 0
    stamps = [f.stamp_ns for f in frames]
    assert all(b > a for a, b in zip(stamps, stamps[1:]))
    # 20 fps: consecutive pairs are about one or a few 50-ms periods apart.
    assert all(0.01e9 < b - a < 1e9 for a, b in zip(stamps, stamps[1:]))
    ids = [f.meta["left_frame_id"] for f in frames]
    assert all(b > a for a, b in zip(ids, ids[1:]))


def test_mono8_and_node_map_features(cti):
    with _capture(cti, pixel_format="Mono8", features={"Width": 320, "Height": 240}) as cap:
        frame = cap.grab()
        nm = cap._acquirers[1].remote_device.node_map
        assert (nm.Width.value, nm.Height.value, nm.PixelFormat.value) == (320, 240, "Mono8")
    for img in (frame.left, frame.right):
        assert img.shape == (240, 320) and img.dtype == np.uint8
        assert set(np.unique(img)) <= {0, 255} and img.max() == 255
    assert frame.meta["pixel_format"] == "Mono8"


def test_software_downsampling_by_24(cti):
    with _capture(cti, features={"Width": 640, "Height": 480}, downsample=24) as cap:
        frame = cap.grab()
    # 640x480 / 24 -> ceil(26.7) x 20 = 27x20, like 1280x1024 -> 54x43.
    assert frame.left.shape == (20, 27, 3) and frame.right.shape == (20, 27, 3)
    assert frame.left.dtype == np.uint8 and frame.meta["downsample"] == 24
    # Mostly white background, the ball averaged into a few darker blocks.
    assert np.median(frame.left) == 255 and frame.left.min() < 255


def test_frame_timeout_at_one_frame_per_second(cti):
    # At 1 Hz the two unsynchronized cameras can be up to 0.5 s apart.
    with _capture(cti, frame_rate_hz=1.0, max_skew_s=0.6) as cap:
        assert cap._acquirers[0].remote_device.node_map.AcquisitionFrameRate.value == 1.0
        t0 = time.monotonic()
        with pytest.raises(CaptureTimeoutError, match="0.200 s timeout.*waiting for left"):
            cap.grab(timeout_s=0.2)
        elapsed = time.monotonic() - t0
        assert 0.2 <= elapsed < 0.6
        # The timeout was the frame rate, not a broken stream: the 1 Hz frames do come.
        frame = cap.grab(timeout_s=3.0)
        assert frame.left.shape == (400, 400, 3)


def test_pairs_beyond_max_skew_are_rejected(cti):
    with _capture(cti, max_skew_s=0.0) as cap:
        with pytest.raises(CaptureTimeoutError, match=r"[1-9]\d* pair\(s\) rejected for skew"):
            cap.grab(timeout_s=0.3)


def test_grab_needs_an_open_capture_and_a_valid_timeout(cti):
    cap = _capture(cti)
    with pytest.raises(CameraError, match="not open"):
        cap.grab()
    with cap:
        with pytest.raises(HardwareConfigError) as exc:
            cap.grab(timeout_s=float("nan"))
        assert exc.value.field == "timeout_s"


# ---------------------------------------------------------------------- shutdown
def test_clean_shutdown_open_close_twice(cti):
    cap = _capture(cti)
    for _ in range(2):
        cap.open()
        cap.open()  # no-op when open
        assert cap.grab().left.shape == (400, 400, 3)
        cap.close()
        cap.close()  # idempotent
        assert not cap.is_open and cap._acquirers == () and cap._harvester is None
    # Everything was released: the producer is free again and the devices can be owned.
    assert len(list_devices(cti)) == 3
    with _capture(cti, "1", "0") as other:
        assert other.grab().sequence == 0


def test_failed_configuration_releases_the_cameras(cti):
    with pytest.raises(HardwareConfigError) as exc:
        _capture(cti, features={"Width": 5000}).open()
    assert exc.value.field == "features.Width" and "Max = 800" in str(exc.value)
    with _capture(cti) as cap:
        assert cap.grab().left.shape == (400, 400, 3)


# ---------------------------------------------------------------------- bad configuration
def test_missing_producer(cti, tmp_path):
    with pytest.raises(NoProducerError, match="does not exist") as exc:
        _capture(str(tmp_path / "FLIR_GenTL.cti")).open()
    assert isinstance(exc.value, FileNotFoundError)
    with pytest.raises(NoProducerError, match="no GenTL producer given"):
        list_devices("")


def test_invalid_producer_files(tmp_path):
    garbage = tmp_path / "garbage.cti"
    garbage.write_bytes(b"\x7fELF this is not a library")
    with pytest.raises(NoProducerError, match="cannot be loaded"):
        check_producer(garbage)
    with pytest.raises(NoProducerError, match="is not a file"):
        check_producer(tmp_path)
    # A real shared library without the GenTL entry points (harvesters would segfault on it).
    with pytest.raises(NoProducerError, match="not a GenTL producer.*GCInitLib"):
        check_producer(_ctypes.__file__)


def test_software_trigger_needs_trigger_features(cti):
    with pytest.raises(HardwareConfigError, match="no feature 'TriggerMode'") as exc:
        _capture(cti, trigger="software").open()
    assert exc.value.field == "trigger"


@pytest.mark.parametrize("kwargs, field, match", [
    ({"features": {"NoSuchFeature": 1}}, "features.NoSuchFeature", "no feature"),
    ({"pixel_format": "BayerRG8"}, "pixel_format", "cannot set PixelFormat"),
    ({"features": {"AcquisitionStart": 1}}, "features.AcquisitionStart", "ICommand, not a value"),
    ({"features": {"Width": "wide"}}, "features.Width", "cannot set Width"),
])
def test_features_the_camera_refuses(cti, kwargs, field, match):
    with pytest.raises(HardwareConfigError, match=match) as exc:
        _capture(cti, **kwargs).open()
    assert exc.value.field == field


@pytest.mark.parametrize("kwargs, field", [
    ({"left": "1", "right": "1"}, "right_serial"),
    ({"timeout_s": 0.0}, "timeout_s"),
    ({"max_skew_s": -1e-3}, "max_skew_s"),
    ({"trigger": "external"}, "trigger"),
    ({"pixel_format": "YUV422_8"}, "pixel_format"),
    ({"frame_rate_hz": float("inf")}, "frame_rate_hz"),
    ({"num_buffers": 0}, "num_buffers"),
    ({"downsample": 0}, "downsample"),
])
def test_constructor_validation(cti, kwargs, field):
    left, right = kwargs.pop("left", "0"), kwargs.pop("right", "1")
    with pytest.raises(HardwareConfigError) as exc:
        GenICamStereoCapture(cti, left, right, **kwargs)
    assert exc.value.field == field


# ---------------------------------------------------------------------- buffer conversion
def test_buffer_conversions():
    rgb = np.arange(2 * 3 * 3, dtype=np.uint8).reshape(2, 3, 3)
    rgba = np.concatenate([rgb, np.full((2, 3, 1), 7, np.uint8)], axis=2)
    bgr = rgb[..., ::-1]
    np.testing.assert_array_equal(buffer_to_array(rgb.ravel(), 3, 2, "RGB8"), bgr)
    np.testing.assert_array_equal(buffer_to_array(bgr.ravel(), 3, 2, "BGR8"), bgr)
    np.testing.assert_array_equal(buffer_to_array(rgba.ravel(), 3, 2, "RGBa8"), bgr)
    bgra = np.concatenate([bgr, np.full((2, 3, 1), 7, np.uint8)], axis=2)
    np.testing.assert_array_equal(buffer_to_array(bgra.ravel(), 3, 2, "BGRa8"), bgr)
    mono = np.arange(6, dtype=np.uint8)
    out = buffer_to_array(mono, 3, 2, "Mono8")
    np.testing.assert_array_equal(out, mono.reshape(2, 3))
    assert not np.shares_memory(out, mono)
    mono16 = np.array([1, 256, 65535, 0, 2, 3], dtype=np.uint16)
    out16 = buffer_to_array(mono16.view(np.uint8), 3, 2, "Mono16")  # raw bytes, little endian
    assert out16.dtype == np.uint16
    np.testing.assert_array_equal(out16, mono16.reshape(2, 3))


@pytest.mark.parametrize("fmt, pattern", [("BayerRG8", "RGGB"), ("BayerGB8", "GBRG"),
                                          ("BayerGR8", "GRBG"), ("BayerBG8", "BGGR")])
def test_bayer_demosaicing_uses_the_genicam_pattern(fmt, pattern):
    """Mosaic a flat colour with the named 2x2 pattern: demosaicing must give it back."""
    b, g, r = 40, 120, 220
    value = {"R": r, "G": g, "B": b}
    raw = np.zeros((16, 16), np.uint8)
    for i, c in enumerate(pattern):
        raw[i // 2::2, i % 2::2] = value[c]
    out = buffer_to_array(raw.ravel(), 16, 16, fmt)
    assert out.shape == (16, 16, 3)
    np.testing.assert_array_equal(out[4:-4, 4:-4].reshape(-1, 3).min(0), [b, g, r])
    np.testing.assert_array_equal(out[4:-4, 4:-4].reshape(-1, 3).max(0), [b, g, r])


def test_bad_buffers():
    with pytest.raises(CameraError, match="too small"):
        buffer_to_array(np.zeros(10, np.uint8), 4, 4, "Mono8")
    with pytest.raises(CameraError, match="unsupported pixel format"):
        buffer_to_array(np.zeros(16, np.uint8), 4, 4, "YCbCr422_8")
    assert "Mono8" in PIXEL_FORMATS and "RGBa8" in PIXEL_FORMATS


# ---------------------------------------------------------------------- pairing and clocks
def _scripted(left, right):
    """poll(side) returning the next stamp of each scripted stream (None: nothing yet)."""
    streams = [list(left), list(right)]

    def poll(side):
        if not streams[side]:
            return None
        stamp = streams[side].pop(0)
        return None if stamp is None else (f"img{side}@{stamp}", stamp, {})
    return poll


def test_pairing_drops_the_older_image():
    left, right, skipped = pair_frames(_scripted([0, 100, 200], [150, 250]), 60, float("inf"))
    assert (left[1], right[1], skipped) == (100, 150, 1)
    left, right, skipped = pair_frames(_scripted([0, 40, 80, 120], [110]), 15, float("inf"))
    assert (left[1], right[1], skipped) == (120, 110, 3)


def test_pairing_waits_for_late_cameras():
    left, right, skipped = pair_frames(_scripted([None, None, 5], [None, 7]), 10, float("inf"))
    assert (left[1], right[1], skipped) == (5, 7, 0)


def test_pairing_with_software_trigger_refires():
    fired = []
    poll = _scripted([0, 1000], [500, 1003])
    left, right, skipped = pair_frames(poll, 10, float("inf"), refire=lambda: fired.append(1))
    assert (left[1], right[1], skipped, len(fired)) == (1000, 1003, 1, 1)


def test_pairing_timeout_names_the_missing_camera():
    ticks = iter(np.arange(0.0, 10.0, 0.1))
    with pytest.raises(CaptureTimeoutError, match=r"waiting for right \(7\); 0 pair"):
        pair_frames(_scripted([1], []), 10, 1.0, names=("left (3)", "right (7)"),
                    clock=lambda: next(ticks))


@settings(max_examples=60, deadline=None)
@given(left=st.lists(st.integers(0, 10 ** 6), min_size=1, max_size=30),
       right=st.lists(st.integers(0, 10 ** 6), min_size=1, max_size=30),
       max_skew=st.integers(0, 10 ** 5))
def test_pairing_property(left, right, max_skew):
    """Sorted streams: an accepted pair is within max_skew; without one, a timeout."""
    left, right = sorted(left), sorted(right)
    ticks = iter(range(10 ** 6))
    try:
        lf, rf, skipped = pair_frames(_scripted(left, right), max_skew, 200,
                                      clock=lambda: next(ticks))
    except CaptureTimeoutError:
        # Drop-older never discards an image that could still pair with a later one, so a
        # timeout means no acceptable pair exists among the images it was shown.
        assert not any(abs(a - b) <= max_skew for a in left for b in right)
        return
    assert abs(lf[1] - rf[1]) <= max_skew
    assert lf[1] in left and rf[1] in right and skipped >= 0


@settings(max_examples=50, deadline=None)
@given(latencies=st.lists(st.integers(10_000, 5_000_000), min_size=1, max_size=100),
       offset=st.integers(-10 ** 15, 10 ** 15))
def test_device_clock_offset_is_the_smallest_latency(latencies, offset):
    clock = DeviceClock(window=64)
    period = 50_000_000
    for i, lat in enumerate(latencies):
        device = 10 ** 12 + i * period
        host = clock.to_host(device, device + offset + lat)
        # The converted stamp is late by the smallest latency of the window, never early.
        assert host - (device + offset) == min(latencies[max(0, i - 63): i + 1])


def test_device_clock_follows_a_clock_step():
    clock = DeviceClock(window=4)
    for i in range(4):
        clock.to_host(i, i + 1000 + 5)
    assert clock.to_host(4, 4 + 2000 + 5) == 4 + 1000 + 5  # old offset still in the window
    for i in range(5, 8):
        clock.to_host(i, i + 2000 + 5)
    assert clock.to_host(8, 8 + 2000 + 5) == 8 + 2000 + 5


class _Module:
    def __init__(self, ns=None, ticks=None):
        self._ns, self._ticks = ns, ticks

    @property
    def timestamp_ns(self):
        if self._ns is None:
            raise gentl.NotAvailableException("timestamps not supported")
        return self._ns

    @property
    def timestamp(self):
        if self._ticks is None:
            raise gentl.NotAvailableException("timestamps not supported")
        return self._ticks


class _Buf:
    def __init__(self, module, freq=10 ** 9):
        self.module, self.timestamp_frequency = module, freq


def test_device_timestamps():
    assert _device_stamp_ns(_Buf(_Module(ns=123_456_789))) == 123_456_789
    assert _device_stamp_ns(_Buf(_Module(ticks=125_000), freq=125_000_000)) == 1_000_000
    assert _device_stamp_ns(_Buf(_Module())) is None  # like Viky
    assert _device_stamp_ns(_Buf(_Module(ns=0, ticks=0))) is None

