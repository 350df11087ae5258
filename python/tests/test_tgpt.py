"""The tgpt Python module against the CLI: same files, same pixels, same errors.

Run by ctest (python_tests) with PYTHONPATH set to the build tree's python/
folder, TGPT_BINARY to the CLI and TGPT_SOURCE_DIR to the project.
"""
import json
import os
import subprocess
import threading
import time

import numpy as np
import pytest

import tgpt

BINARY = os.environ.get("TGPT_BINARY", "tgpt")
SOURCE = os.environ.get("TGPT_SOURCE_DIR", os.path.join(os.path.dirname(__file__), "..", ".."))
BLENDER = os.path.join(SOURCE, "tests", "data", "blender")


def cli(*args):
    r = subprocess.run([BINARY, *args], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    return r


@pytest.fixture(scope="module")
def gpt(tmp_path_factory):
    """Four gpt frames of the Cornell box at 24x24, rendered by the CLI."""
    d = tmp_path_factory.mktemp("gpt")
    cli("render", os.path.join(SOURCE, "data", "scenes", "cornell.json"), "--out",
        str(d / "g.%04d.exr"), "--frames", "0-3", "--spp", "2", "--mode", "gpt", "--width", "24",
        "--height", "24", "--quiet")
    return d


def test_read_write_round_trip_is_byte_identical(gpt, tmp_path):
    src = str(gpt / "g.0001.exr")
    frame = tgpt.read_frame(src)
    assert frame["dx.R"].shape == (24, 24) and frame["dx.R"].dtype == np.float32
    assert {"R", "G", "B", "dt.valid", "forward.u", "Variance.G"} <= set(frame)
    meta = tgpt.read_metadata(src)
    assert meta["mode"] == "gpt" and meta["frame"] == 1 and meta["read_as"] == "tgpt"
    out = str(tmp_path / "copy.exr")
    tgpt.write_frame(out, frame, meta)
    assert open(out, "rb").read() == open(src, "rb").read()
    # Only some channels, and float64 arrays are accepted (cast to float32).
    part = tgpt.read_frame(src, channels=["R", "dx.R"])
    assert sorted(part) == ["R", "dx.R"]
    tgpt.write_frame(str(tmp_path / "f64.exr"), {k: v.astype(np.float64) for k, v in part.items()})
    back = tgpt.read_frame(str(tmp_path / "f64.exr"))
    assert np.array_equal(back["dx.R"], part["dx.R"])


def test_a_window_file_round_trips_with_its_inputs(gpt, tmp_path):
    """A window file's header, tgpt:inputs included, comes back as it was
    written, so a copy made through Python still blends."""
    parts = tmp_path / "parts"
    common = ["reconstruct", "--in", str(gpt / "g.%04d.exr"), "--out", str(tmp_path / "o.%04d.exr"),
              "--solver", "cg", "--temporal", "--window", "4", "--step", "4", "--parts", str(parts),
              "--quiet"]
    cli(*common, "--solve-window", "0")
    src = str(parts / "window.0000.exr")
    meta = tgpt.read_metadata(src)
    assert meta["window"] == 0 and len(meta["inputs"]) == 16
    tgpt.write_frame(src, tgpt.read_frame(src), meta)
    cli(*common, "--blend")


@pytest.mark.parametrize("solver", tgpt.solvers())
def test_every_solver_gives_the_cli_pixels(gpt, tmp_path, solver):
    src = str(gpt / "g.0002.exr")
    out = str(tmp_path / "o.exr")
    cli("reconstruct", "--in", src, "--out", out, "--solver", solver, "--quiet")
    expected = tgpt.read_frame(out)
    result, summary = tgpt.solve([tgpt.read_frame(src)], solver=solver)
    for c in "RGB":
        assert np.array_equal(result[0][c], expected[c]), (solver, c)
    assert summary["terms"] == ["data", "dx", "dy"]
    assert [ch["channel"] for ch in summary["channels"]] == ["R", "G", "B"]
    assert summary["channels"][0]["solver"].startswith(solver)
    # The file-based call writes the CLI's file, byte for byte.
    mine = str(tmp_path / "p.exr")
    s = tgpt.reconstruct(src, mine, solver=solver)
    assert open(mine, "rb").read() == open(out, "rb").read()
    assert s["solver"] == solver and len(s["windows"]) == 1


def test_a_temporal_window_with_features_matches_the_cli(gpt, tmp_path):
    pattern = str(gpt / "g.%04d.exr")
    out = str(tmp_path / "t.%04d.exr")
    cli("reconstruct", "--in", pattern, "--out", out, "--solver", "cg", "--temporal", "--window",
        "4", "--step", "4", "--features", "--quiet")
    frames = [tgpt.read_frame(pattern % k) for k in range(4)]
    # The metadata says the feature layers had more camera samples than the
    # colour (aux_spp), which turns on the albedo regressors, as in the CLI.
    metadata = [tgpt.read_metadata(pattern % k) for k in range(4)]
    assert metadata[0]["aux_spp"] > 2 * metadata[0]["spp"]
    result, summary = tgpt.solve(frames, metadata, solver="cg", temporal=True, features=True)
    assert summary["terms"] == ["data", "dx", "dy", "dt", "features"]
    assert summary["features"]["albedo_regressors"] is True
    assert summary["temporal_rows"] > 0
    for k in range(4):
        expected = tgpt.read_frame(out % k)
        for c in "RGB":
            # One window: the CLI's blend divides its Hann-weighted sum by the weight.
            np.testing.assert_allclose(result[k][c], expected[c], rtol=1e-6, atol=1e-7)
    s = tgpt.reconstruct(pattern, str(tmp_path / "u.%04d.exr"), solver="cg", temporal=True,
                         window=4, step=4, features=True)
    for k in range(4):
        assert (open(str(tmp_path / "u.%04d.exr") % k, "rb").read() ==
                open(out % k, "rb").read())
    assert s["temporal"] is True and s["windows"][0]["features"]["pixels"] == 4 * 24 * 24


def test_the_very_direct_split_is_added_back_as_the_cli_does(tmp_path):
    d = tmp_path
    cli("render", os.path.join(SOURCE, "data", "scenes", "cornell.json"), "--out",
        str(d / "v.%04d.exr"), "--frames", "0", "--spp", "2", "--mode", "gpt", "--very-direct",
        "--no-dt", "--width", "24", "--height", "24", "--quiet")
    src = str(d / "v.0000.exr")
    meta = tgpt.read_metadata(src)
    assert meta["gradients"] == "radiance - emitted"
    cli("reconstruct", "--in", src, "--out", str(d / "o.exr"), "--solver", "cg", "--quiet")
    expected = tgpt.read_frame(str(d / "o.exr"))
    frame = tgpt.read_frame(src)
    assert frame["emitted.R"].max() > 0
    result, _ = tgpt.solve([frame], [meta], solver="cg")
    for c in "RGB":
        assert np.array_equal(result[0][c], expected[c]), c
    # Without the metadata the frame is taken as "radiance": another answer.
    other, _ = tgpt.solve([frame], solver="cg")
    assert not np.array_equal(other[0]["R"], expected["R"])


def test_whole_pixel_dt_rows_follow_the_metadata_as_the_cli_does(tmp_path):
    d = tmp_path
    cli("render", os.path.join(SOURCE, "data", "scenes", "mirror_glass_pan.json"), "--out",
        str(d / "w.%04d.exr"), "--frames", "0-2", "--spp", "2", "--mode", "gpt",
        "--dt", "replay", "--width", "24", "--height", "24", "--quiet")
    paths = [str(d / "w.%04d.exr") % k for k in range(3)]
    meta = [tgpt.read_metadata(p) for p in paths]
    assert meta[0]["dt_motion"] == "whole pixels"
    cli("reconstruct", "--in", str(d / "w.%04d.exr"), "--out", str(d / "o.%04d.exr"),
        "--solver", "cg", "--temporal", "--quiet")
    frames = [tgpt.read_frame(p) for p in paths]
    result, _ = tgpt.solve(frames, meta, solver="cg", temporal=True)
    for k in range(3):
        expected = tgpt.read_frame(str(d / "o.%04d.exr") % k)
        for c in "RGB":
            assert np.array_equal(result[k][c], expected[c]), (k, c)
    # Without the metadata the rows sample p + forward bilinearly: another answer.
    other, _ = tgpt.solve(frames, solver="cg", temporal=True)
    assert not np.array_equal(other[0]["R"], result[0]["R"])


def test_a_link_whose_mask_comes_from_motion_checks_that_motion(gpt):
    """The frame before has no dt.valid, so the link's mask comes from this
    frame's backward motion, which the solve reads and so checks, as the CLI
    would refuse such a file."""
    frames = [tgpt.read_frame(str(gpt / "g.%04d.exr") % k) for k in range(2)]
    frames[0] = {c: a for c, a in frames[0].items() if not c.startswith("dt")}
    frames[1]["backward.u"] = frames[1]["backward.u"].copy()
    frames[1]["backward.u"][3, 4] = np.nan
    with pytest.raises(tgpt.Error, match=r"frames\[1\]: 1 non-finite values? \(backward\.u 1 NaN"):
        tgpt.solve(frames, solver="cg", temporal=True, max_iter=5)
    frames[1]["backward.u"][3, 4] = 0
    tgpt.solve(frames, solver="cg", temporal=True, max_iter=5)


def test_the_default_configuration_and_its_summary_are_the_clis(gpt, tmp_path):
    """Without solver keywords reconstruct() chooses as tgpt reconstruct
    does, also for a strided frame list (no temporal terms), and its
    summary has the fields of the CLI's --json report."""
    for frames in ("0-3", "0-3x2"):
        mine = tgpt.reconstruct(str(gpt / "g.%04d.exr"), str(tmp_path / "p.%04d.exr"),
                                frames=frames)
        j = str(tmp_path / "c.json")
        cli("reconstruct", "--in", str(gpt / "g.%04d.exr"), "--out", str(tmp_path / "c.%04d.exr"),
            "--frames", frames, "--json", j, "--quiet")
        theirs = json.load(open(j))
        assert set(mine) == set(theirs), (frames, set(mine) ^ set(theirs))
        for key in theirs:
            if key not in ("seconds", "memory", "windows", "outputs"):
                assert mine[key] == theirs[key], (frames, key)
        assert set(mine["memory"]) == set(theirs["memory"])
        assert mine["temporal"] == (frames == "0-3"), frames
        for k in ([0, 1, 2, 3] if frames == "0-3" else [0, 2]):
            assert (tmp_path / f"p.{k:04d}.exr").read_bytes() == \
                (tmp_path / f"c.{k:04d}.exr").read_bytes(), (frames, k)


def test_blender_frames_and_metrics_match_the_cli(tmp_path):
    noisy = os.path.join(BLENDER, "noisy", "frame_####.exr")
    out = str(tmp_path / "b.####.exr")
    s = tgpt.reconstruct(noisy, out, frames="1-6")
    assert s["default_configuration"].startswith("--solver irls --temporal --features")
    assert s["layers"] == "Blender/Cycles multilayer (view layer 'ViewLayer')"
    assert s["windows"][0]["terms"] == ["data", "dt=0", "features"]
    ref = [tgpt.read_frame(os.path.join(BLENDER, "reference", f"frame_{k:04d}.exr"))
           for k in range(1, 7)]
    test = [tgpt.read_frame(str(tmp_path / f"b.{k:04d}.exr")) for k in range(1, 7)]
    mine = tgpt.metrics(ref, test)
    j = str(tmp_path / "m.json")
    cli("metrics", "--ref", os.path.join(BLENDER, "reference", "frame_####.exr"), "--test", out,
        "--json", j, "--quiet")
    theirs = json.load(open(j))["mean"]
    for key in ("relMSE", "MSE", "SSIM", "temporal_relMSE", "tOF"):
        assert mine[key] == pytest.approx(theirs[key], rel=1e-12), key
    assert set(tgpt.metrics(ref[0], test[0])) == {"relMSE", "MSE", "SSIM"}


def test_errors_are_tgpt_errors_with_the_cli_messages(gpt, tmp_path):
    with pytest.raises(tgpt.Error, match=r"missing\.exr: no such file"):
        tgpt.read_frame(str(tmp_path / "missing.exr"))
    src = str(gpt / "g.0001.exr")
    with pytest.raises(tgpt.Error, match=r"unknown solver 'magic'|solver 'magic'"):
        tgpt.solve([tgpt.read_frame(src)], solver="magic")
    with pytest.raises(tgpt.Error, match=r"unknown option 'colour'"):
        tgpt.solve([tgpt.read_frame(src)], colour=1)
    with pytest.raises(tgpt.Error, match=r"alpha -1: must be in \[0, 1e\+06\]"):
        tgpt.solve([tgpt.read_frame(src)], solver="cg", alpha=-1)
    # (As the options' check words it; the problem's own check would say
    # "problem: beta".)
    with pytest.raises(tgpt.Error, match=r"^beta 1e\+150: must be in \[0, 1e\+06\]"):
        tgpt.solve([tgpt.read_frame(src)], solver="cg", temporal=True, beta=1e150)
    tgpt.solve([tgpt.read_frame(src)], solver="cg", alpha=1e6, max_iter=5)
    # With variance weights a valid alpha can still square past the float
    # the solvers keep: under a low floor the colour's least variance here,
    # about 3e-10, weighs 1/3e-10, times alpha^2 = 1e12.
    with pytest.raises(tgpt.Error, match=r"the colour term's largest squared weight, .* is beyond 1e\+20"):
        tgpt.solve([tgpt.read_frame(src)], solver="cg", weights="variance", variance_floor=1e-12,
                   alpha=1e6)
    tgpt.solve([tgpt.read_frame(src)], solver="cg", weights="variance", alpha=1e6, max_iter=5)
    with pytest.raises(tgpt.Error, match=r"option 'alpha': cannot use a str here"):
        tgpt.solve([tgpt.read_frame(src)], solver="cg", alpha="big")
    with pytest.raises(tgpt.Error, match=r"option 'window' is reconstruct\(\)'s"):
        tgpt.solve([tgpt.read_frame(src)], solver="cg", window=4)
    with pytest.raises(tgpt.Error, match=r"frame 0: cannot use a int here"):
        tgpt.solve([3], solver="cg")
    color = {c: tgpt.read_frame(src)[c] for c in "RGB"}
    with pytest.raises(tgpt.Error, match=r"frame 0: missing layer 'dx' \(without gradients"):
        tgpt.solve([color], solver="cg")
    with pytest.raises(tgpt.Error, match=r"metrics: no reference frames"):
        tgpt.metrics([], [])
    with pytest.raises(tgpt.Error, match=r"channel 'G' is 3x2, the others 4x4"):
        tgpt.write_frame(str(tmp_path / "x.exr"),
                         {"R": np.zeros((4, 4)), "G": np.zeros((2, 3))})
    assert not os.path.exists(str(tmp_path / "x.exr"))
    with pytest.raises(tgpt.Error, match=r"refusing to overwrite an input"):
        tgpt.reconstruct(src, src, solver="cg")
    bad = tmp_path / "map.json"
    bad.write_text('{"color": ["R", "G", "R"]}')
    with pytest.raises(tgpt.Error, match=r"map\.json: channel 'R' is mapped twice"):
        tgpt.read_frame(src, layers=str(bad))
    # The CLI says the same, on one line.
    r = subprocess.run([BINARY, "info", src, "--layers", str(bad)], capture_output=True, text=True)
    assert r.returncode == 1 and "channel 'R' is mapped twice" in r.stderr


def test_solves_release_the_gil(gpt):
    """While a solve runs, another Python thread keeps running (it could not
    if the solve held the GIL)."""
    frames = [tgpt.read_frame(str(gpt / f"g.{k:04d}.exr")) for k in range(4)]
    ticks = []
    done = threading.Event()

    def tick():
        while not done.is_set():
            ticks.append(time.perf_counter())
            time.sleep(0.001)

    t = threading.Thread(target=tick)
    t.start()
    try:
        time.sleep(0.01)
        start = time.perf_counter()
        tgpt.solve(frames, solver="ceres", temporal=True)
        end = time.perf_counter()
    finally:
        done.set()
        t.join()
    during = [x for x in ticks if start + 0.01 < x < end - 0.01]
    assert end - start > 0.05, "the solve is too short to tell"
    # A tick every ~1 ms while the solve runs, allowing for a busy machine.
    assert len(during) >= 0.2 * (end - start - 0.02) / 0.001, (len(during), end - start)


def test_bad_inputs_from_memory_are_refused_in_one_line(gpt, tmp_path):
    """Inputs that only Python can hand in (no file could hold them), and a
    layer map named as the output."""
    src = str(gpt / "g.0001.exr")
    frame = tgpt.read_frame(src)
    # A NaN in a feature layer would spread over the regression's boxes.
    bad = dict(frame)
    bad["depth.Z"] = frame["depth.Z"].copy()
    bad["depth.Z"][3, 3] = np.nan
    with pytest.raises(tgpt.Error, match=r"frames\[0\]: 1 non-finite values \(depth\.Z 1 NaN"):
        tgpt.solve([bad], solver="cg", features=True)
    # Without features depth is not read, so it is not checked (as the CLI).
    tgpt.solve([bad], solver="cg")
    # A variance the weights read, as tgpt reconstruct refuses it in a file.
    var = dict(frame)
    var["dxVariance.G"] = frame["dxVariance.G"].copy()
    var["dxVariance.G"][2, 1] = np.inf
    with pytest.raises(tgpt.Error, match=r"frames\[0\]: 1 non-finite values \(dxVariance\.G 0 NaN 1 Inf\)"):
        tgpt.solve([var], solver="cg", weights="variance")
    tgpt.solve([var], solver="cg")  # uniform weights do not read it
    # Sides beyond what a file may have (and beyond int).
    # The shape is checked before the (copying) conversion: 2^32 + 8 would
    # be truncated to 8 in int, and would take 16 GiB to convert.
    wide = np.broadcast_to(np.float32(0), (1, 2**32 + 8))
    with pytest.raises(tgpt.Error, match=r"channel 'R' is 4294967304x1; a side may be at most 65536"):
        tgpt.write_frame(str(tmp_path / "w.exr"), {"R": wide, "G": wide, "B": wide})
    assert not os.path.exists(str(tmp_path / "w.exr"))
    # No pixels: a one-line error, not OpenCV's assertion.
    empty = {c: np.zeros((0, 8), np.float32) for c in "RGB"}
    with pytest.raises(tgpt.Error, match=r"metrics: the frames are empty \(8x0\)"):
        tgpt.metrics(empty, empty)
    # The layer map is an input too: an output of the same name is refused
    # and the map is left as it was.
    layer_map = tmp_path / "map.json"
    text = '{"color": ["R", "G", "B"], "dx": ["dx.R", "dx.G", "dx.B"], "dy": ["dy.R", "dy.G", "dy.B"]}'
    layer_map.write_text(text)
    with pytest.raises(tgpt.Error, match=r"map\.json.*refusing to overwrite an input"):
        tgpt.reconstruct(src, str(layer_map), solver="cg", layers=str(layer_map))
    assert layer_map.read_text() == text


def test_solve_answers_the_frames_it_was_given_while_the_list_grows(gpt):
    """solve() releases the GIL; a thread that appends to the frame list
    meanwhile must not change how many frames come back (it read past the
    answer, and crashed, when the list's new length was used)."""
    frames = [tgpt.read_frame(str(gpt / f"g.{k:04d}.exr")) for k in range(4)]
    given = list(frames)
    done = threading.Event()

    def grow():
        while not done.is_set():
            frames.append(given[0])
            time.sleep(0.0005)

    t = threading.Thread(target=grow)
    t.start()
    try:
        out, _ = tgpt.solve(frames, solver="ceres", temporal=True)
        after = len(frames)
    finally:
        done.set()
        t.join()
    # The thread may append before solve() has read the list; what comes
    # back is what it read, not what the list held when the solve ended.
    assert len(given) <= len(out) < after, (len(given), len(out), after)


def test_paths_may_be_pathlike_or_bytes_and_a_nul_is_refused(gpt, tmp_path):
    """Paths are what os.fspath gives (str, bytes, pathlib), to the byte, as
    open() takes them; a NUL, which C would cut the path at, is refused."""
    import pathlib
    import shutil
    src = gpt / "g.0001.exr"
    frame = tgpt.read_frame(pathlib.Path(src))
    assert np.array_equal(frame["R"], tgpt.read_frame(str(src))["R"])
    assert tgpt.read_metadata(os.fsencode(src))["frame"] == 1
    tgpt.write_frame(tmp_path / "p.exr", frame, tgpt.read_metadata(src))
    assert (tmp_path / "p.exr").read_bytes() == src.read_bytes()
    # A folder whose name is not UTF-8 (Latin-1 "é"): the summary names it as
    # os.fsdecode does, so that os.fsencode gives back the bytes.
    folder = os.path.join(os.fsencode(tmp_path), b"caf\xe9")
    os.mkdir(folder)
    shutil.copy(src, os.path.join(folder, b"g.0001.exr"))
    out = pathlib.Path(os.fsdecode(folder)) / "o.####.exr"
    s = tgpt.reconstruct(os.path.join(folder, b"g.####.exr"), out, solver="cg")
    assert os.fsencode(s["outputs"][0]["output"]) == os.path.join(folder, b"o.0001.exr")
    assert os.path.exists(os.path.join(folder, b"o.0001.exr"))
    with pytest.raises(tgpt.Error, match=r"caf\\xe9.*missing\.exr: no such file"):
        tgpt.read_frame(os.path.join(folder, b"missing.exr"))
    # The file before the NUL exists: it must not be read in its place.
    with pytest.raises(tgpt.Error, match=r"path: contains a NUL byte"):
        tgpt.read_frame(str(src) + "\0.other")
    with pytest.raises(tgpt.Error, match=r"output: contains a NUL byte"):
        tgpt.reconstruct(str(src), str(tmp_path / "q.exr\0x"), solver="cg")
    assert not os.path.exists(tmp_path / "q.exr")
    with pytest.raises(tgpt.Error, match=r"path: cannot use a int here"):
        tgpt.read_frame(3)
    with pytest.raises(tgpt.Error, match=r"frames: cannot use a int here"):
        tgpt.reconstruct(str(src), str(tmp_path / "r.exr"), frames=1, solver="cg")

    class Interrupting:
        def __fspath__(self):
            raise KeyboardInterrupt
    with pytest.raises(KeyboardInterrupt):  # not made a tgpt.Error
        tgpt.read_frame(Interrupting())


def test_names_that_are_not_utf8_round_trip(gpt, tmp_path):
    """EXR channel names and attributes are bytes. Those that are not UTF-8
    come back as os.fsdecode would make them, and go back into a file
    unchanged; a NUL in a name is refused."""
    src = str(gpt / "g.0001.exr")
    frame = tgpt.read_frame(src, channels=["R", "G", "B"])
    name = os.fsdecode(b"caf\xe9.R")  # Latin-1, as another tool may write it
    frame[name] = frame["R"]
    meta = tgpt.read_metadata(src)
    meta["scene"] = os.fsdecode(b"sc\xe8ne.json")
    out = str(tmp_path / "l.exr")
    tgpt.write_frame(out, frame, meta)
    back = tgpt.read_frame(out)
    assert name in back and np.array_equal(back[name], frame["R"])
    again = tgpt.read_metadata(out)
    assert again["scene"] == meta["scene"] and name in again["channels"]
    # A matrix may be a 4x4 array or list, as well as read_metadata's 16 floats.
    m = np.arange(16, dtype=np.float64).reshape(4, 4)
    tgpt.write_frame(out, frame, {"world_to_camera": m, "world_to_ndc": m.tolist()})
    again = tgpt.read_metadata(out)
    assert again["world_to_camera"] == again["world_to_ndc"] == list(range(16))
    for bad, message in [([True] * 16, r"'world_to_camera'\[0\]: cannot use a bool here"),
                         ([0.5] * 15 + [True], r"'world_to_camera'\[15\]: cannot use a bool here"),
                         ([1j] * 16, r"'world_to_camera'\[0\]: cannot use a complex here"),
                         (np.full(16, 1j), r"'world_to_camera': an array of complex128, not of"),
                         (np.zeros((2, 8)), r"'world_to_camera': an array of shape \(16,\) or \(4, 4\)"),
                         (list(range(15)), r"'world_to_camera': 16 numbers or 4 rows of 4, not 15"),
                         ([[1, 2], [3], [4], [5]], r"'world_to_camera'\[0\]: not a row of 4 numbers"),
                         ("0" * 16, r"'world_to_camera': cannot use a str here")]:
        with pytest.raises(tgpt.Error, match=message):
            tgpt.write_frame(str(tmp_path / "m.exr"), frame, {"world_to_camera": bad})
    assert not os.path.exists(tmp_path / "m.exr")
    with pytest.raises(tgpt.Error, match=r"a channel name: contains a NUL byte"):
        tgpt.write_frame(str(tmp_path / "n.exr"), {"R\0x": frame["R"]})
    assert not os.path.exists(tmp_path / "n.exr")


def test_options_and_arrays_are_taken_as_they_are_meant(gpt):
    """A flag is True or False (2 is not a flag), a count is not True, and a
    complex array is not silently cut to its real part. Non-finite metrics
    stay floats."""
    src = str(gpt / "g.0001.exr")
    frame = tgpt.read_frame(src)
    with pytest.raises(tgpt.Error, match=r"option 'temporal': cannot use a int here"):
        tgpt.solve([frame], solver="cg", temporal=2)
    with pytest.raises(tgpt.Error, match=r"option 'max_iter': cannot use a bool here"):
        tgpt.solve([frame], solver="cg", max_iter=True)
    with pytest.raises(tgpt.Error, match=r"option 'alpha': cannot use a bool here"):
        tgpt.solve([frame], solver="cg", alpha=True)
    import decimal
    for count in (5.0, decimal.Decimal("5.7")):  # int() would cut the second to 5
        with pytest.raises(tgpt.Error, match=r"option 'max_iter': cannot use a (float|Decimal) here"):
            tgpt.solve([frame], solver="cg", max_iter=count)
    for big in (2**33, 10**5000):  # the second has too many digits to print
        with pytest.raises(tgpt.Error, match=r"option 'max_iter': out of range"):
            tgpt.solve([frame], solver="cg", max_iter=big)
    with pytest.raises(tgpt.Error, match=r"option 'alpha': out of range"):
        tgpt.solve([frame], solver="cg", alpha=10**400)
    # numpy's scalars are what arrays hand out, and an int is a number: they
    # are taken, as are tuples for lists and bytes for names.
    a, sa = tgpt.solve((frame,), solver=b"cg", alpha=np.float32(0.5), max_iter=np.int64(20),
                       features=np.bool_(True))
    b, sb = tgpt.solve([frame], solver="cg", alpha=0.5, max_iter=20, features=True)
    assert np.array_equal(a[0]["R"], b[0]["R"])
    assert "features" in sa["terms"] and sa["terms"] == sb["terms"]
    c, _ = tgpt.solve([frame], solver="cg", alpha=1, max_iter=20)
    d, _ = tgpt.solve([frame], solver="cg", alpha=1.0, max_iter=20)
    assert np.array_equal(c[0]["R"], d[0]["R"])
    assert sorted(tgpt.read_frame(src, channels=np.array(["R", "G"]))) == ["G", "R"]
    # As in the CLI, a solver-specific option the solver would ignore.
    with pytest.raises(tgpt.Error, match=r"--preconditioner applies to --solver cg, irls, admm or pdhg"):
        tgpt.solve([frame], solver="dct", preconditioner="jacobi")
    bad = dict(frame)
    bad["R"] = frame["R"] + 1j
    with pytest.raises(tgpt.Error, match=r"channel 'R' is complex"):
        tgpt.solve([bad], solver="cg")
    # Integer codes or a mask would be read as radiance; float16 and float64
    # are floats, cast to float32.
    for dtype in (np.uint8, np.int32, np.bool_):
        bad["R"] = np.ones((frame["R"].shape), dtype)
        with pytest.raises(tgpt.Error, match=r"channel 'R' is an array of (uint8|int32|bool), not of floats"):
            tgpt.solve([bad], solver="cg")
    for dtype in (np.float16, np.float64):
        good = dict(frame)
        good["R"] = frame["R"].astype(dtype)
        tgpt.solve([good], solver="cg", max_iter=2)
    # The keywords are checked before any frame is read, so that a misspelt
    # option is what a call with two faults reports.
    with pytest.raises(tgpt.Error, match=r"unknown option 'colour'"):
        tgpt.solve([], colour=1)
    with pytest.raises(tgpt.Error, match=r"unknown option 'colour'"):
        tgpt.solve([bad], colour=1)
    ref = {c: np.zeros((4, 4), np.float32) for c in "RGB"}
    test = {c: np.full((4, 4), np.inf, np.float32) for c in "RGB"}
    # Scores of non-finite pixels would read as measurements; tgpt metrics
    # refuses them too.
    with pytest.raises(tgpt.Error, match=r"test\[0\]: 48 non-finite values \(R 0 NaN 16 Inf, G"):
        tgpt.metrics(ref, test)
    nan = {c: np.full((4, 4), np.nan, np.float32) for c in "RGB"}
    with pytest.raises(tgpt.Error, match=r"reference\[1\]: 48 non-finite values"):
        tgpt.metrics([ref, nan], [ref, ref])


def test_what_a_call_names_is_what_it_does(gpt, tmp_path):
    """Arguments that would be dropped or read as something else are refused:
    a frame under another format's name, an empty channel list, a misspelt
    or impossible metadata entry, one frame scored against a list."""
    src = str(gpt / "g.0001.exr")
    frame = tgpt.read_frame(src)
    meta = tgpt.read_metadata(src)
    # The file would be OpenEXR whatever its name (as the CLI's --out).
    with pytest.raises(tgpt.Error,
                       match=r"x\.png: written as OpenEXR, so the name must end in \.exr"):
        tgpt.write_frame(str(tmp_path / "x.png"), frame, meta)
    assert not os.path.exists(str(tmp_path / "x.png"))
    # reconstruct() checks the name before it reads a pixel, as the CLI
    # does: the NaN would be found only then.
    nan = dict(frame)
    nan["R"] = frame["R"].copy()
    nan["R"][1, 1] = np.nan
    tgpt.write_frame(str(tmp_path / "n.0001.exr"), nan, meta)
    with pytest.raises(tgpt.Error, match=r"o\.0001\.png: written as OpenEXR"):
        tgpt.reconstruct(str(tmp_path / "n.%04d.exr"), str(tmp_path / "o.%04d.png"), solver="cg")
    with pytest.raises(tgpt.Error, match=r"non-finite"):
        tgpt.reconstruct(str(tmp_path / "n.%04d.exr"), str(tmp_path / "o.%04d.exr"), solver="cg")
    assert not os.path.exists(str(tmp_path / "o.0001.png"))
    tgpt.write_frame(str(tmp_path / "x.EXR"), frame, meta)
    # An empty list would read every channel; None does that.
    with pytest.raises(tgpt.Error, match=r"channels: an empty list \(None reads every channel\)"):
        tgpt.read_frame(src, channels=[])
    assert sorted(tgpt.read_frame(src, channels=None)) == sorted(frame)
    # read_metadata's own keys go back in; a misspelt one would be dropped.
    for bad, message in ((dict(meta, sample_count=4), r"metadata: unknown key 'sample_count'"),
                         (dict(meta, spp=-5), r"metadata 'spp': -5 is below 0"),
                         (dict(meta, aux_spp=-1), r"metadata 'aux_spp': -1 is below 0"),
                         (dict(meta, frame=-2), r"metadata 'frame': -2 is below 0"),
                         (dict(meta, window=-1), r"metadata 'window': -1 is below 0"),
                         (dict(meta, world_to_ndc=np.full((4, 4), np.nan)),
                          r"metadata 'world_to_ndc': not finite"),
                         (dict(meta, world_to_camera=[[0.0] * 4] * 3 + [[0, 0, 0, np.inf]]),
                          r"metadata 'world_to_camera': not finite")):
        with pytest.raises(tgpt.Error, match=message):
            tgpt.write_frame(str(tmp_path / "y.exr"), frame, bad)
    assert not os.path.exists(str(tmp_path / "y.exr"))
    # spp 0: a reference made otherwise (bench/make_synthetic.cpp writes it).
    tgpt.write_frame(str(tmp_path / "y.exr"), frame, dict(meta, spp=0, aux_spp=0, frame=0))
    assert tgpt.read_metadata(str(tmp_path / "y.exr"))["spp"] == 0
    # One frame against a list: give both as dicts or both as lists.
    rgb = {c: frame[c] for c in "RGB"}
    for reference, test in ((rgb, [rgb]), ([rgb], rgb)):
        with pytest.raises(tgpt.Error, match=r"metrics: one frame \(a dict\) against a list"):
            tgpt.metrics(reference, test)
    assert tgpt.metrics([rgb], [rgb]) == tgpt.metrics(rgb, rgb)
