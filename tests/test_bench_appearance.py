"""bench_appearance's held-out worlds: each derived raster is one band on the source's georeference (the
near-infrared band, the luminance at half the resolution, the inverted luminance), and the benchmark skips
cleanly where the NAIP data is absent."""

import sys
from pathlib import Path

import numpy as np
import pytest

rasterio = pytest.importorskip("rasterio")
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import bench_appearance  # noqa: E402


@pytest.fixture
def naip_like(tmp_path):
    from rasterio.transform import from_origin

    rng = np.random.default_rng(0)
    bands = rng.integers(0, 256, (4, 64, 80)).astype(np.uint8)
    path = tmp_path / "m_0000000_se_14_1_20160701.tif"
    with rasterio.open(path, "w", driver="GTiff", width=80, height=64, count=4, dtype="uint8",
                       crs="EPSG:26914", transform=from_origin(500000.0, 5200000.0, 5.0, 5.0)) as dst:
        dst.write(bands)
    return path, bands.astype(np.float64)


def test_derived_worlds_keep_the_georeference(naip_like, tmp_path):
    path, bands = naip_like
    grey = 0.299 * bands[0] + 0.587 * bands[1] + 0.114 * bands[2]
    out = {}
    for kind in ("NIR", "coarse", "inverted"):
        with rasterio.open(bench_appearance.derived_world(kind, path, tmp_path)) as ds:
            assert ds.count == 1 and ds.crs.to_epsg() == 26914 and ds.transform.a == 5.0
            out[kind] = ds.read(1).astype(np.float64)
    np.testing.assert_array_equal(out["NIR"], bands[3])
    np.testing.assert_allclose(out["inverted"], 255 - grey, atol=0.5)
    coarse = out["coarse"]
    assert abs(coarse.mean() - grey.mean()) < 2.0
    assert np.abs(np.diff(coarse, axis=1)).mean() < 0.5 * np.abs(np.diff(grey, axis=1)).mean()  # blurred
    with pytest.raises(ValueError, match="unknown world kind"):
        bench_appearance.derived_world("thermal", path, tmp_path)


def test_the_benchmark_skips_without_the_data(tmp_path, monkeypatch, capsys):
    import bench_crossdate

    monkeypatch.setattr(bench_crossdate, "NAIP", tmp_path / "absent")
    monkeypatch.setattr(bench_appearance, "NAIP", tmp_path / "absent")
    monkeypatch.setattr(sys, "argv", ["bench_appearance.py"])
    bench_appearance.main()
    assert "skipped" in capsys.readouterr().out
