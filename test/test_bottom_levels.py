"""The split of a bottom heightmap into per-level rectangles and residual masks."""
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from packing_planner.geometry.bottom_levels import BottomHeightmapError, bottom_levels
from packing_planner.geometry.landing import landing_height_map


def rebuild(levels) -> np.ndarray:
    """The bottom heightmap the parts describe; raises if two parts claim one pixel."""
    bottom = np.full(levels.shape, np.inf, np.float32)
    for part in levels.parts:
        pieces = [(row, col, np.ones((rows, cols), bool)) for row, col, rows, cols in part.rectangles]
        if part.mask is not None:
            pieces.append((*part.mask_corner, part.mask.astype(bool)))
        for row, col, piece in pieces:
            window = bottom[row : row + piece.shape[0], col : col + piece.shape[1]]
            assert np.all(np.isinf(window[piece])), "a pixel is in two parts"
            window[piece] = part.level
    return bottom


def eq1_landing(box_heightmap: np.ndarray, bottom: np.ndarray) -> np.ndarray:
    """Eq. 1 by brute force: per footprint pixel, the box shifted under it less its bottom height."""
    (rows, cols), (foot_rows, foot_cols) = box_heightmap.shape, bottom.shape
    valid_rows, valid_cols = rows - foot_rows + 1, cols - foot_cols + 1
    inside = np.full((valid_rows, valid_cols), -np.inf, np.float32)
    for s, t in zip(*np.nonzero(np.isfinite(bottom))):
        inside = np.maximum(inside, box_heightmap[s : s + valid_rows, t : t + valid_cols] - bottom[s, t])
    landing = np.full(box_heightmap.shape, np.nan, np.float32)
    first_row, first_col = foot_rows // 2, foot_cols // 2  # centre of a footprint at corner (0, 0)
    landing[first_row : first_row + valid_rows, first_col : first_col + valid_cols] = inside
    return landing


def test_a_flat_bottom_with_a_rim_is_one_rectangle_plus_residuals():
    bottom = np.full((30, 40), 0.004, np.float32)
    bottom[2:-2, 3:-3] = 0.0
    bottom[0, 0] = np.inf
    levels = bottom_levels(bottom)
    assert [part.level for part in levels.parts] == [0.0, pytest.approx(0.004)]
    flat, rim = levels.parts
    assert flat.rectangles == ((2, 3, 26, 34),) and flat.mask is None
    assert rim.rectangles and rim.mask is not None  # the rim's sides stack, its top and bottom rows do not
    np.testing.assert_array_equal(rebuild(levels), bottom)
    rng = np.random.default_rng(5)
    spiky = np.zeros((60, 70), np.float32)
    spiky[rng.integers(0, 60, 30), rng.integers(0, 70, 30)] = rng.uniform(0, 0.01, 30)
    np.testing.assert_array_equal(landing_height_map(spiky, levels), eq1_landing(spiky, bottom))


@settings(max_examples=60, deadline=None, derandomize=True)
@given(
    arrays(np.int8, st.tuples(st.integers(1, 25), st.integers(1, 25)), elements=st.integers(-1, 4)),
)
def test_the_parts_rebuild_every_bottom_exactly(quanta):
    bottom = np.where(quanta < 0, np.inf, quanta * 0.001).astype(np.float32)
    if not np.isfinite(bottom).any():
        bottom[0, 0] = 0.0
    bottom[np.isfinite(bottom)] -= bottom[np.isfinite(bottom)].min()
    levels = bottom_levels(bottom)
    np.testing.assert_array_equal(rebuild(levels), bottom)
    # the kernel on the split gives Eq. 1's landing heights
    box = np.random.default_rng(quanta.size).uniform(0, 0.05, (40, 40)).astype(np.float32)
    np.testing.assert_array_equal(landing_height_map(box, levels), eq1_landing(box, bottom))


@pytest.mark.parametrize(
    ("bottom", "message"),
    [
        (np.zeros(3), "2-D"),
        (np.full((2, 2), np.inf), "empty footprint"),
        (np.array([[0.0, np.nan]]), "only finite heights"),
        (np.array([[0.01, 0.02]]), "minimum 0"),
    ],
)
def test_bad_bottoms_are_rejected_with_the_reason(bottom, message):
    with pytest.raises(BottomHeightmapError, match=message):
        bottom_levels(bottom)
