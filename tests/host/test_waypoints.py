# Waypoint CSV loading: what is accepted, and a one-line DdrError naming the file and line for everything else.
import numpy as np
import pytest

from ddr.errors import DdrError
from ddr.waypoints import MAX_POINTS, load_waypoints


def write(tmp_path, text, name="path.csv"):
    p = tmp_path / name
    p.write_text(text)
    return p


def refused(tmp_path, text, *fragments):
    p = write(tmp_path, text)
    with pytest.raises(DdrError) as e:
        load_waypoints(p)
    msg = str(e.value)
    assert "\n" not in msg and str(p) in msg
    for f in fragments:
        assert f in msg, msg
    return msg


def test_reads_x_and_y(tmp_path):
    xy, v = load_waypoints(write(tmp_path, "x_m,y_m\n0,0\n0.5,0\n0.5,0.5\n"))
    assert xy.dtype == float and xy.shape == (3, 2)
    assert np.array_equal(xy, [[0, 0], [0.5, 0], [0.5, 0.5]])
    assert v is None


def test_reads_speeds_in_any_column_order_with_comments_and_blank_lines(tmp_path):
    text = "# zig-zag, 0.5 m legs\n\n v_m_s , y_m, x_m\n0.3,0,0\n# slow for the corner\n0.1, 0, 0.5\n\n0.3,1e-1,0.5\n"
    xy, v = load_waypoints(write(tmp_path, text))
    assert np.array_equal(xy, [[0, 0], [0.5, 0], [0.5, 0.1]])
    assert np.array_equal(v, [0.3, 0.1, 0.3])


def test_a_byte_order_mark_is_not_part_of_the_header(tmp_path):
    p = tmp_path / "bom.csv"
    p.write_bytes(b"\xef\xbb\xbfx_m,y_m\r\n0,0\r\n1,0\r\n")
    assert load_waypoints(p)[0].shape == (2, 2)


def test_a_missing_file(tmp_path):
    p = tmp_path / "nowhere.csv"
    with pytest.raises(DdrError, match="nowhere.csv: cannot read it"):
        load_waypoints(p)


def test_a_binary_file(tmp_path):
    p = tmp_path / "bin.csv"
    p.write_bytes(b"\xff\xfe\x00\x81")
    with pytest.raises(DdrError, match="not a text file"):
        load_waypoints(p)


@pytest.mark.parametrize("text", ["", "\n\n", "# only a comment\n"])
def test_an_empty_file(tmp_path, text):
    refused(tmp_path, text, "empty")


def test_no_header_row(tmp_path):
    refused(tmp_path, "0,0\n1,0\n", "line 1", "no header row")


def test_wrong_header(tmp_path):
    refused(tmp_path, "x,y\n0,0\n1,0\n", "line 1", "unknown columns 'x', 'y'")
    refused(tmp_path, "x_m,y_m,heading\n0,0,0\n1,0,0\n", "line 1", "unknown column 'heading'")
    refused(tmp_path, "# comment\nx_m,v_m_s\n0,1\n1,1\n", "line 2", "lacks y_m")
    refused(tmp_path, "x_m,y_m,x_m\n0,0,0\n", "line 1", "x_m appears twice")


def test_bad_numbers(tmp_path):
    refused(tmp_path, "x_m,y_m\n0,0\n1,abc\n", "line 3", "y_m 'abc' is not a number")
    refused(tmp_path, "x_m,y_m\n0,0\n1,\n", "line 3", "y_m '' is not a number")
    refused(tmp_path, "x_m,y_m\n0,0\n1,0,2\n", "line 3", "3 fields, the header has 2")
    refused(tmp_path, "x_m,y_m\n0,0\n1\n", "line 3", "1 fields")


@pytest.mark.parametrize("value", ["nan", "NaN", "inf", "-inf"])
def test_non_finite_numbers(tmp_path, value):
    refused(tmp_path, "x_m,y_m\n0,0\n%s,1\n" % value, "line 3", "x_m is %s, not a finite number" % value)


@pytest.mark.parametrize("value", ["0", "-0.2"])
def test_speeds_must_be_positive(tmp_path, value):
    refused(tmp_path, "x_m,y_m,v_m_s\n0,0,0.3\n1,0,%s\n" % value, "line 3", "v_m_s must be > 0")


def test_at_least_two_waypoints(tmp_path):
    refused(tmp_path, "x_m,y_m\n", "0 waypoints, at least 2")
    refused(tmp_path, "x_m,y_m\n1,1\n", "1 waypoint, at least 2")


def test_consecutive_duplicates_are_refused_but_returning_later_is_not(tmp_path):
    refused(tmp_path, "x_m,y_m\n0,0\n1,0\n1.0,0.0\n", "line 4", "same point as the waypoint before")
    xy, _ = load_waypoints(write(tmp_path, "x_m,y_m\n0,0\n1,0\n0,0\n"))
    assert xy.shape == (3, 2)


def test_at_most_max_points(tmp_path):
    rows = "".join("%d,0\n" % i for i in range(MAX_POINTS))
    assert load_waypoints(write(tmp_path, "x_m,y_m\n" + rows))[0].shape == (MAX_POINTS, 2)
    refused(tmp_path, "x_m,y_m\n" + rows + "-1,0\n", "line %d" % (MAX_POINTS + 2), "more than %d" % MAX_POINTS)
