"""bag_recorder's image decimation (issue 14): every Nth image stamp of each camera group,
both images of a pair together, read from the raw CDR header."""
import pytest

from dhc_recorder.bag_recorder_node import ImageDecimator, cdr_header_stamp, image_group


def image_cdr(sec, nanosec, little=True):
    """Serialized sensor_msgs/Image with this stamp (through rclpy's serializer)."""
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import Image
    m = Image()
    m.header.stamp.sec, m.header.stamp.nanosec = sec, nanosec
    m.header.frame_id = "stereo_optical"
    m.height, m.width, m.encoding, m.step = 1, 2, "mono8", 2
    m.data = b"\x01\x02"
    data = serialize_message(m)
    assert data[1] == 1                       # CDR little endian, as every ROS 2 publisher writes
    return data


def test_stamp_is_read_from_the_cdr_header():
    assert cdr_header_stamp(image_cdr(1700000000, 123456789)) == (1700000000, 123456789)
    assert cdr_header_stamp(image_cdr(-5, 7)) == (-5, 7)
    big = b"\x00\x00\x00\x00" + (12).to_bytes(4, "big") + (34).to_bytes(4, "big")
    assert cdr_header_stamp(big) == (12, 34)
    assert cdr_header_stamp(b"\x00\x01\x00\x00\x01") is None


def test_camera_groups():
    assert image_group("/r1/stereo/left/image_raw") == "/r1/stereo"
    assert image_group("/r1/stereo/right/image_raw") == "/r1/stereo"
    assert image_group("/r2/stereo/left/image_raw/compressed") == "/r2/stereo/left"
    assert image_group("/cam/image") == "/cam"


def test_every_third_pair_is_kept_whole_per_robot():
    dec = ImageDecimator(3)
    kept = []
    for k in range(9):
        for robot in ("r1", "r2"):
            # the right image of r2 arrives before its left one
            sides = ("left", "right") if robot == "r1" else ("right", "left")
            for side in sides:
                if dec.keep(f"/{robot}/stereo/{side}/image_raw", image_cdr(100 + k, 0)):
                    kept.append((robot, side, k))
    for robot in ("r1", "r2"):
        for side in ("left", "right"):
            assert [k for r, s, k in kept if (r, s) == (robot, side)] == [0, 3, 6]


@pytest.mark.parametrize("every,want", [(1, 5), (0, 0), (2, 3)])
def test_all_none_or_half(every, want):
    dec = ImageDecimator(every)
    assert sum(dec.keep("/r1/stereo/left/image_raw", image_cdr(k, 0)) for k in range(5)) == want


@pytest.mark.parametrize("bad", [-1, 1.5, True, "2"])
def test_bad_image_every_is_rejected(bad):
    with pytest.raises(ValueError, match="image_every"):
        ImageDecimator(bad)
