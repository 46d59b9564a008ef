import warnings

import cv2
import numpy as np
import pytest

from mabgrasp.errors import ConfigError, DatasetError, ShapeError
from mabgrasp.planar.shapes import (
    builtin_names,
    builtin_shape,
    dataset_files,
    load_dataset,
    load_shape,
    parse_label,
    resolve_shape,
    shape_from_mask,
)


def test_disc_sdf_matches_analytic_distance():
    s = builtin_shape("disc", grid_size=40)
    c = (40 - 1) / 2
    gx, gy = np.meshgrid(np.arange(40.0), np.arange(40.0))
    radius = 0.85 * 20  # the disc's farthest point is scaled to fill * M / 2
    analytic = np.hypot(gx - c, gy - c) - radius
    # Rasterisation at 512 px and resampling: a tenth of a cell at most.
    assert np.abs(s.sdf - analytic).max() < 0.15
    assert s.sdf[20, 20] < 0 and s.sdf[0, 0] > 0


def test_builtins_all_build():
    for name in builtin_names():
        s = builtin_shape(name)
        assert s.sdf.shape == (40, 40)
        assert 20 < s.mask.sum() < 1600
        # The border is background, so jaws start outside.
        assert (s.sdf[0] > 0).all() and (s.sdf[-1] > 0).all()


def test_all_kimia_load_with_labels(kimia_dir):
    files = dataset_files(kimia_dir)
    assert len(files) == 99
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        shapes = load_dataset(kimia_dir)
    assert len(shapes) == 99
    labels = [s.label for s in shapes]
    assert sorted(set(labels), key=int) == [str(i) for i in range(1, 10)]
    assert all(labels.count(str(i)) == 11 for i in range(1, 10))
    # The three two-piece images warn that a piece was dropped.
    dropped = {str(w.message).split(":")[0] for w in caught if "dropped" in str(w.message)}
    assert {"trainimage2_4", "trainimage5_5", "trainimage5_6"} <= dropped
    for s in shapes:
        assert s.mask.sum() > 30
        assert (s.sdf[0] > 0).all() and (s.sdf[:, 0] > 0).all()


def test_polarity_is_detected(kimia_dir, tmp_path):
    img = cv2.imread(str(kimia_dir / "trainimage1_1.png"), cv2.IMREAD_GRAYSCALE)
    cv2.imwrite(str(tmp_path / "inv.png"), 255 - img)
    a = load_shape(kimia_dir / "trainimage1_1.png")
    b = load_shape(tmp_path / "inv.png")
    assert np.abs(a.sdf - b.sdf).max() < 1e-9


def test_border_touching_shape_is_padded(tmp_path):
    img = np.zeros((64, 64), np.uint8)
    img[10:64, 20:40] = 255  # touches the bottom edge
    cv2.imwrite(str(tmp_path / "edge.png"), img)
    s = load_shape(tmp_path / "edge.png")
    assert (s.sdf[-1] > 0).all()


def test_gif_and_mpeg7_naming(tmp_path):
    from PIL import Image

    img = np.zeros((50, 50), np.uint8)
    img[10:40, 15:35] = 255
    Image.fromarray(img).save(tmp_path / "bone-3.gif")
    s = load_shape(tmp_path / "bone-3.gif")
    assert s.label == "bone"
    assert parse_label("trainimage7_11.png") == "7"
    assert parse_label("apple-12.gif") == "apple"
    assert parse_label("whatever.png") is None


@pytest.mark.parametrize(
    "content", [b"", b"not an image at all", b"\x89PNG\r\n\x1a\nbroken"]
)
def test_unreadable_file(tmp_path, content):
    p = tmp_path / "bad.png"
    p.write_bytes(content)
    with pytest.raises(ShapeError):
        load_shape(p)


def test_empty_and_full_silhouettes(tmp_path):
    with pytest.raises(ShapeError, match="empty"):
        shape_from_mask(np.zeros((30, 30), bool))
    with pytest.raises(ShapeError, match="fills the frame"):
        shape_from_mask(np.ones((30, 30), bool))
    blank = np.zeros((30, 30), np.uint8)
    cv2.imwrite(str(tmp_path / "blank.png"), blank)
    with pytest.raises(ShapeError, match="empty"):
        load_shape(tmp_path / "blank.png")


def test_bad_grid_and_names(tmp_path):
    with pytest.raises(ConfigError, match="grid_size"):
        builtin_shape("disc", grid_size=7)
    with pytest.raises(ShapeError, match="unknown built-in"):
        builtin_shape("dodecahedron")
    with pytest.raises(ShapeError, match="neither"):
        resolve_shape(str(tmp_path / "missing.png"))
    with pytest.raises(DatasetError):
        load_dataset(tmp_path)
