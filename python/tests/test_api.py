"""`import omniloc`: the Python API on the sample logs, against the command line's own output."""

import json
import threading
import time

import numpy as np
import pytest

from conftest import SAMPLES, cli, need

omniloc = need("omniloc")

TRAIN = SAMPLES / "train-cloudy.mcap"
NIGHT = SAMPLES / "test-night.mcap"
TIMINGS = [f for f in omniloc.ESTIMATE_DTYPE.names if f.startswith("us_")]


def without_timings(v):
    if isinstance(v, dict):
        return {k: without_timings(x) for k, x in v.items() if k != "ms_per_image"}
    if isinstance(v, list):
        return [without_timings(x) for x in v]
    return v


def assert_same_estimates(a, b):
    assert len(a) == len(b) and len(a) > 0
    for field in omniloc.ESTIMATE_DTYPE.names:
        if field in TIMINGS:
            continue
        x, y = a[field], b[field]
        if x.dtype == np.float64:
            # Equal to the bit, NaN (absent) where the other is.
            assert np.array_equal(x, y, equal_nan=True), field
        else:
            assert list(x) == list(y), field


def test_a_map_built_from_python_is_the_command_lines_byte_for_byte(cli_map, tmp_path):
    m = omniloc.Map.build([str(TRAIN)])
    m.save(tmp_path / "py.omap")
    assert (tmp_path / "py.omap").read_bytes() == cli_map.read_bytes()
    info = m.info()
    assert info["config"]["rough"] == "lda" and info["images"] > 100
    # Parameters in the command line's spellings change the map as the flags do.
    other = omniloc.Map.build([str(TRAIN)], zones="spectral:4", rough="nb", thin=1.0, seed=3)
    cli("map", "build", TRAIN, "--zones", "spectral:4", "--rough", "nb", "--thin", "1", "--seed", "3", "-o", tmp_path / "other.omap")
    other.save(tmp_path / "other-py.omap")
    assert (tmp_path / "other-py.omap").read_bytes() == (tmp_path / "other.omap").read_bytes()
    assert len(other.info()["zone_names"]) == 4


def test_a_map_updated_from_python_is_the_command_lines_byte_for_byte(cli_map, tmp_path):
    sunny = SAMPLES / "test-sunny.mcap"
    m = omniloc.Map.load(cli_map)
    grown = m.update(add=[sunny], date="2026-12-17")
    grown.save(tmp_path / "py.omap")
    cli("map", "update", cli_map, sunny, "--date", "2026-12-17", "-o", tmp_path / "cli.omap")
    assert (tmp_path / "py.omap").read_bytes() == (tmp_path / "cli.omap").read_bytes()
    assert [s.get("added") for s in grown.info()["sources"]] == [None, "2026-12-17"]
    assert m.info()["images"] < grown.info()["images"]  # the loaded map is unchanged
    back = grown.update(remove=["test-sunny.mcap"])
    back.save(tmp_path / "back.omap")
    assert (tmp_path / "back.omap").read_bytes() == cli_map.read_bytes()
    with pytest.raises(omniloc.MapError, match="already in the map"):
        grown.update(add=[sunny])


def test_localize_gives_the_command_lines_estimates_and_report(cli_map, tmp_path):
    m = omniloc.Map.load(cli_map)
    for method in ["hierarchical", "global-nn"]:
        out = tmp_path / f"{method}.mcap"
        cli("localize", cli_map, NIGHT, "--method", method, "-o", out, "--json", tmp_path / "r.json")
        theirs = omniloc.read_estimates(out)
        mine = m.localize(NIGHT, method=method)
        assert_same_estimates(mine, theirs)
        assert mine.dtype == omniloc.ESTIMATE_DTYPE
        assert (mine["method"] == method).all()
        report = omniloc.report(mine)
        assert without_timings(report) == without_timings(json.loads((tmp_path / "r.json").read_text()))
        assert 50 < report["hit_ratio"] <= 100
        # The report of the log itself, as `omniloc report --json` reads it.
        assert without_timings(omniloc.report(out)) == without_timings(report)


def test_an_exact_search_is_the_command_lines_exact_search(cli_map, tmp_path):
    out = tmp_path / "exact.mcap"
    cli("localize", cli_map, NIGHT, "--search", "exact", "-o", out)
    mine = omniloc.Map.load(cli_map, search="exact").localize(NIGHT)
    assert_same_estimates(mine, omniloc.read_estimates(out))
    # The sample map's zones are small: both kinds search them exactly, to the same estimates.
    assert_same_estimates(mine, omniloc.Map.load(cli_map).localize(NIGHT))
    with pytest.raises(omniloc.InputError, match="indexed, exact or graph"):
        omniloc.Map.load(cli_map, search="fast")


def test_tracking_gives_the_command_lines_tracked_estimates(cli_map, tmp_path):
    m = omniloc.Map.load(cli_map)
    out = tmp_path / "tracked.mcap"
    cli("localize", cli_map, NIGHT, "--track", "-o", out, "--seed", "7", "--particles", "800")
    theirs = omniloc.read_estimates(out)
    both = m.track(NIGHT, seed=7, particles=800, single_image=True)
    assert_same_estimates(both, theirs)
    tracked = m.track(NIGHT, seed=7, particles=800)
    assert (tracked["track"] == "causal").all() and len(tracked) == len(both) // 2
    # Tracking beats single images on the night tour, as the README's table says.
    single = both[both["track"] == ""]
    assert omniloc.report(tracked)["hit_ratio"] > omniloc.report(single)["hit_ratio"] + 10
    smoothed = m.track(NIGHT, mode="smoothed", seed=7, particles=800)
    assert (smoothed["track"] == "smoothed").all()
    assert not np.array_equal(smoothed["x"], tracked["x"])


def test_describe_from_numpy_matches_describe_on_the_log(tmp_path):
    log = omniloc.read_log(NIGHT)
    cli("describe", NIGHT, "--npy", tmp_path / "night")
    theirs = np.load(tmp_path / "night.npy")
    mine = omniloc.describe(log.images, log.calibration)
    assert mine.dtype == np.float32 and mine.shape == theirs.shape
    # A log's frames are described from each JPEG's luma plane; numpy images come as RGB, whose
    # luma carries the colour decode's rounding (a fifth of a level on average): the two agree to
    # that rounding (measured 2.2e-3 at most), not to the bit.
    np.testing.assert_allclose(mine, theirs, atol=5e-3)
    assert (np.sum(mine * theirs, axis=1) > 0.9999).all()
    np.testing.assert_allclose(np.linalg.norm(mine, axis=1), 1.0, rtol=1e-5)
    # Another descriptor, and one image alone.
    gist = omniloc.describe(log.images[0], log.calibration, descriptor="gist")
    assert gist.shape == (1, 256) and not np.allclose(gist[0], mine[0], atol=0.05)
    coarse = omniloc.describe(log.images[:3], log.calibration, omniloc.descriptor_config("hog", cells=8))
    assert coarse.shape == (3, 64)


def test_read_log_gives_images_and_the_poses_in_their_names():
    log = omniloc.read_log(NIGHT)
    assert len(log) == log.info["frames"] == 60
    c = log.calibration.fields
    assert log.images.shape == (60, c["height"], c["width"], 3) and log.images.dtype == np.uint8
    # COLD names carry the laser pose: t<time>_x<x>_y<y>_a<heading>.jpeg
    for f in log.frames[:5]:
        parts = {p[0]: float(p[1:]) for p in f["name"].removesuffix(".jpeg").split("_")}
        assert abs(parts["x"] - f["x"]) < 1e-9 and abs(parts["y"] - f["y"]) < 1e-9
        assert abs(parts["a"] - f["heading"]) < 1e-9
    assert set(log.frames["room"]) >= {"CR-A"} and log.frames["truth"].all()
    assert (np.diff(log.frames["time_ns"].astype(np.int64)) > 0).all()
    # Night images are dark, and not black.
    assert 5 < log.images.mean() < 120


def test_images_and_descriptors_localize_as_the_log_does(cli_map):
    m = omniloc.Map.load(cli_map)
    log = omniloc.read_log(NIGHT)
    from_log = m.localize(NIGHT)
    from_images = m.localize(images=log.images)
    from_descriptors = m.localize(descriptors=omniloc.describe(log.images, m.calibration, m.descriptor))
    # RGB images are described to within the luma's rounding of the log's JPEGs (the test
    # above): the same zones, and the same map image for all but a few frames (measured: 59 of
    # 60).
    same = (from_images["x"] == from_log["x"]) & (from_images["y"] == from_log["y"])
    assert same.mean() >= 0.95, same
    for est in (from_images, from_descriptors):
        assert np.array_equal(est["x"], from_images["x"]) and np.array_equal(est["y"], from_images["y"])
        assert list(est["zone"]) == list(from_log["zone"])
        assert np.isnan(est["error_cm"]).all()
    # Headings come from the images' compass signatures; descriptors alone have none here. Where
    # the map image is the same, so is the heading to a thousandth of a radian (measured 0.0008).
    turn = np.angle(np.exp(1j * (from_images["heading"] - from_log["heading"])))
    assert (np.abs(turn[same]) < 0.01).all(), turn
    compass = m.localize(images=log.images[:4], method="visual-compass")
    assert len(compass) == 4
    with pytest.raises(omniloc.InputError, match="visual compass"):
        m.localize(descriptors=np.zeros((1, 256), np.float32), method="visual-compass")


def test_errors_are_typed_and_name_what_is_wrong(cli_map, tmp_path):
    with pytest.raises(omniloc.MapError, match="nowhere.omap"):
        omniloc.Map.load(tmp_path / "nowhere.omap")
    damaged = tmp_path / "damaged.omap"
    damaged.write_bytes(cli_map.read_bytes()[:-100])
    with pytest.raises(omniloc.MapError, match="damaged.omap"):
        omniloc.Map.load(damaged)
    m = omniloc.Map.load(cli_map)
    with pytest.raises(omniloc.LogError, match="missing.mcap"):
        m.localize(tmp_path / "missing.mcap")
    half = tmp_path / "half.mcap"
    half.write_bytes(NIGHT.read_bytes()[:300_000])
    with pytest.raises(omniloc.LogError, match="half.mcap"):
        m.localize(half)
    with pytest.raises(omniloc.InputError, match="method"):
        m.localize(NIGHT, method="best")
    with pytest.raises(omniloc.InputError, match="one of log, images or descriptors"):
        m.localize()
    with pytest.raises(omniloc.InputError, match="values"):
        m.localize(descriptors=np.zeros((2, 10), np.float32))
    with pytest.raises(omniloc.InputError, match=r"\(N, H, W, 3\)"):
        omniloc.describe(np.zeros((2, 8, 8), np.uint8).reshape(1, 2, 8, 8), m.calibration)
    with pytest.raises(omniloc.InputError, match="no map parameter"):
        omniloc.Map.build([str(TRAIN)], colour="blue")
    with pytest.raises(omniloc.InputError, match="zones"):
        omniloc.Map.build([str(TRAIN)], zones="hexagons")
    with pytest.raises(omniloc.InputError, match="cels"):
        omniloc.descriptor_config("hog", cels=8)
    with pytest.raises(omniloc.InputError, match="min_confidence"):
        m.localize(NIGHT, min_confidence=2.0)
    with pytest.raises(omniloc.InputError, match="images are"):
        m.localize(images=np.zeros((1, 10, 10, 3), np.uint8))
    assert issubclass(omniloc.MapError, omniloc.OmnilocError)


def test_the_gil_is_released_while_omniloc_works(cli_map):
    m = omniloc.Map.load(cli_map)
    ticks = []
    done = threading.Event()

    def count():
        while not done.is_set():
            ticks.append(time.perf_counter())
            time.sleep(0.001)

    t = threading.Thread(target=count)
    t.start()
    start = time.perf_counter()
    m.localize(NIGHT)
    m.track(NIGHT)
    end = time.perf_counter()
    done.set()
    t.join()
    during = [x for x in ticks if start < x < end]
    # With the GIL held the counter would stall for the whole call; it ticks throughout.
    assert len(during) > 0.3 * (end - start) / 0.0015, (len(during), end - start)
