"""Every input path of a demonstration hardened (issue 21): the orion-demo/1
folder reader, DemoWriter, the .mp4 and .r3d importers and the demo command
line either accept an input or refuse it with one clear error naming the file,
and a refusal writes nothing and changes no input.

Property-based tests mutate a valid camera.json / meta.json / gt.json; a corpus
of hand-made bad folders, archives and flags goes through
``python -m orion_drake.demo``.
"""

import copy
import json
import os
import shutil
import subprocess
import sys
import tempfile
import zipfile
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import cv2
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from fuzzing import examples
from orion_drake import importers
from orion_drake.contact_sheet import contact_sheet, write_sheet
from orion_drake.errors import OrionError
from orion_drake.importers import import_mp4, import_r3d, jpeg_size, lzfse_raw_size
from orion_drake.video import (
    CameraInfo,
    DemoFormatError,
    DemoWriter,
    open_demo,
    validate_demo,
)

W, H, N = 16, 12, 3
CAMERA = CameraInfo(width=W, height=H, fx=14.0, fy=14.5, cx=7.5, cy=5.5, fps=10.0,
                    depth_scale=0.001, X_WC=np.eye(4))
META = {"objects": ["blue mug", "cork coaster"], "description": "A person puts the mug down."}
GT = {"frames": N,
      "objects": {"mug": {"X_WO": [np.eye(4).ravel().tolist()] * N},
                  "coaster": {"X_WO": [np.eye(4).ravel().tolist()] * N}},
      "steps": [{"target": "mug", "reference": "coaster", "motion_start_frame": 1,
                 "motion_end_frame": 2, "grasp_frame": 0, "release_frame": N}],
      "hand": {"grip_closed": [False, True, False]}}
SETTINGS = settings(**examples(30), deadline=None,
                    suppress_health_check=[HealthCheck.too_slow])


def make_demo(path: Path, depth: bool = True, camera: CameraInfo = CAMERA, **kw) -> Path:
    """A tiny valid demonstration (N frames of 16x12), written with DemoWriter."""
    rng = np.random.default_rng(0)
    with DemoWriter(path, camera, with_depth=depth, **kw) as w:
        for _ in range(N):
            w.add_frame(rng.integers(0, 256, (H, W, 3), dtype=np.uint8),
                        rng.uniform(0.3, 2.0, (H, W)) if depth else None)
        w.write_json("meta.json", META)
        w.write_json("gt.json", GT)
    return path


def make_mp4(path: Path, n: int = 6) -> Path:
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), 10.0, (W, H))
    assert writer.isOpened()
    for i in range(n):
        writer.write(np.full((H, W, 3), 30 * i, np.uint8))
    writer.release()
    return path


def make_r3d(path: Path, n: int = 2, *, metadata: bytes | None = None, jpg_size=(W, H),
             depth_size=(8, 6), depth_bytes: bytes | None = None, extra=()) -> Path:
    """A small Record3D export; the keywords spoil one part of it."""
    import liblzfse

    dw, dh = depth_size
    K = [14.0, 0.0, 0.0, 0.0, 14.5, 0.0, 7.5, 5.5, 1.0]  # column-major
    meta = metadata if metadata is not None else json.dumps(
        {"w": W, "h": H, "dw": 8, "dh": 6, "fps": 30, "K": K}).encode()
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("metadata", meta)
        for i in range(n):
            jpg = cv2.imencode(".jpg", np.full((jpg_size[1], jpg_size[0], 3), 50, np.uint8))[1]
            z.writestr(f"rgbd/{i}.jpg", jpg.tobytes())
            depth = np.full((dh, dw), 0.8, np.float32).tobytes()
            z.writestr(f"rgbd/{i}.depth", depth_bytes if depth_bytes is not None
                       else liblzfse.compress(depth))
        for name, data in extra:
            z.writestr(name, data)
    return path


@pytest.fixture(scope="module")
def template(tmp_path_factory) -> Path:
    return make_demo(tmp_path_factory.mktemp("template") / "demo")


def snapshot(root: Path) -> dict[str, bytes | None]:
    """Every path under ``root`` -> its bytes (None for a folder)."""
    return {str(p.relative_to(root)): (None if p.is_dir() else p.read_bytes())
            for p in sorted(root.rglob("*"))}


def assert_one_error(error: BaseException, needle: str) -> None:
    assert isinstance(error, OrionError), repr(error)
    text = str(error)
    assert "\n" not in text and needle in text, text


# --- the reader: mutated JSON files ------------------------------------------

def _paths(value, prefix=()):
    """Every path (tuple of keys / indices) into a JSON value."""
    yield prefix
    if isinstance(value, dict):
        for k, v in value.items():
            yield from _paths(v, prefix + (k,))
    elif isinstance(value, list):
        for i, v in enumerate(value[:2]):
            yield from _paths(v, prefix + (i,))


_leaf = st.one_of(st.none(), st.booleans(), st.integers(-10**30, 10**30),
                  st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=6))
_json = st.recursive(_leaf, lambda c: st.one_of(st.lists(c, max_size=3),
                                                 st.dictionaries(st.text(max_size=4), c, max_size=3)),
                     max_leaves=6)


def _set(doc, path, value, delete=False):
    if not path:
        return value
    target = doc
    for key in path[:-1]:
        target = target[key]
    if delete:
        del target[path[-1]]
    else:
        target[path[-1]] = value
    return doc


@st.composite
def _mutated(draw, doc):
    """``doc`` with one change: a value replaced (any JSON, NaN and Infinity
    included), a key deleted or added, or the JSON text spoiled."""
    doc = copy.deepcopy(doc)
    kind = draw(st.sampled_from(["replace", "delete", "add", "text"]))
    paths = list(_paths(doc))
    if kind == "replace":
        doc = _set(doc, draw(st.sampled_from(paths)), draw(_json))
    elif kind == "delete":
        path = draw(st.sampled_from([p for p in paths if p and isinstance(p[-1], str)]))
        doc = _set(doc, path, None, delete=True)
    elif kind == "add":
        doc[draw(st.text(min_size=1, max_size=6))] = draw(_json)
    text = json.dumps(doc, allow_nan=True).encode()
    if kind == "text":
        how = draw(st.sampled_from(["bytes", "cut", "nest", "nan"]))
        at = draw(st.integers(0, len(text)))
        if how == "bytes":
            text = text[:at] + draw(st.sampled_from([b"\xff", b"\xc3", b"\x80\x80", b"\xed\xa0\x80"])) + text[at:]
        elif how == "cut":
            text = text[:at]
        elif how == "nest":
            depth = draw(st.integers(1, 3000))
            text = b"[" * depth + text + b"]" * depth
        else:
            text = text.replace(b"1.0", draw(st.sampled_from([b"NaN", b"Infinity", b"-Infinity", b"1e999"])), 1)
    return text


def _verdict(template: Path, name: str, text: bytes):
    """The reader's answer for the template with ``name`` holding ``text``:
    the Demo, or the error."""
    with tempfile.TemporaryDirectory() as d:
        demo_dir = Path(d) / "demo"
        shutil.copytree(template, demo_dir)
        (demo_dir / name).write_bytes(text)
        try:
            return validate_demo(demo_dir) and open_demo(demo_dir)
        except Exception as e:  # noqa: BLE001 - the property is about the type.
            return e


def _check_verdict(verdict, name: str) -> None:
    if isinstance(verdict, BaseException):
        assert isinstance(verdict, DemoFormatError), repr(verdict)
        assert_one_error(verdict, name)
        return
    cam = verdict.camera
    assert np.isfinite(cam.K).all() and cam.fx > 0 and cam.fy > 0 and 0 < cam.fps <= 1000
    assert (cam.width, cam.height) == (W, H) and cam.depth_scale > 0
    if verdict.meta is not None:
        assert all(isinstance(o, str) for o in verdict.meta.get("objects", []))
    if verdict.gt is not None:
        assert verdict.gt["frames"] == N and len(verdict.gt["hand"]["grip_closed"]) == N


@SETTINGS
@given(data=st.data())
def test_mutated_camera_json_accepted_or_one_error(template, data):
    doc = json.loads((template / "camera.json").read_text())
    _check_verdict(_verdict(template, "camera.json", data.draw(_mutated(doc))), "camera.json")


@SETTINGS
@given(data=st.data())
def test_mutated_meta_json_accepted_or_one_error(template, data):
    _check_verdict(_verdict(template, "meta.json", data.draw(_mutated(META))), "meta.json")


@settings(SETTINGS, **examples(40))
@given(data=st.data())
def test_mutated_gt_json_accepted_or_one_error(template, data):
    _check_verdict(_verdict(template, "gt.json", data.draw(_mutated(GT))), "gt.json")


_BAD_NUMBERS = st.one_of(st.sampled_from([None, True, False, "640", [], {}, float("nan"),
                                          float("inf"), -float("inf"), 10**400, -1e300]),
                         st.text(max_size=3))


@SETTINGS
@given(key=st.sampled_from(["width", "height", "fx", "fy", "cx", "cy", "fps", "depth_scale"]),
       value=_BAD_NUMBERS)
def test_camera_field_of_wrong_type_is_refused(template, key, value):
    doc = json.loads((template / "camera.json").read_text())
    doc[key] = value  # None as depth_scale: none, which depth/ needs.
    verdict = _verdict(template, "camera.json", json.dumps(doc, allow_nan=True).encode())
    assert isinstance(verdict, DemoFormatError), (key, value)
    text_level = isinstance(value, float) and not np.isfinite(value)  # NaN / Infinity text
    assert_one_error(verdict, "camera.json: not valid JSON" if text_level else f"camera.json: {key}")


@SETTINGS
@given(width=st.sampled_from([W, 0, -16, 16.0, True, 10**9, 8193]),
       fx=st.sampled_from([14.0, 0.0, -14.0, float("nan"), float("inf"), 1e30, np.float64(14.0)]),
       fps=st.sampled_from([10.0, 10, 0.0, -5.0, float("nan"), 1e6]),
       depth_scale=st.sampled_from([0.001, None, 0.0, -0.001, float("inf")]))
def test_writer_refuses_what_the_reader_refuses(width, fx, fps, depth_scale):
    camera = CameraInfo(width=width, height=H, fx=fx, fy=14.0, cx=7.5, cy=5.5, fps=fps,
                        depth_scale=depth_scale)
    with tempfile.TemporaryDirectory() as d:
        try:
            make_demo(Path(d) / "demo", camera=camera)
        except OrionError as e:
            assert_one_error(e, "DemoWriter")
            assert os.listdir(d) == []  # Refused before writing anything.
            return
        assert open_demo(Path(d) / "demo").camera.fx == fx


# --- the reader: hand-made folders --------------------------------------------

def _spoil(template: Path, tmp: Path, spoil) -> Path:
    demo = tmp / "demo"
    shutil.copytree(template, demo)
    spoil(demo)
    return demo


def _json_edit(name, **changes):
    def spoil(demo):
        doc = json.loads((demo / name).read_text())
        doc.update(changes)
        (demo / name).write_text(json.dumps(doc))
    return spoil


BAD_FOLDERS = {
    "camera fx negative": (_json_edit("camera.json", fx=-1.0), "camera.json: fx"),
    "camera fps above the cap": (_json_edit("camera.json", fps=5000), "camera.json: fps"),
    "camera width as a string": (_json_edit("camera.json", width="16"), "camera.json: width"),
    "camera format of another version": (_json_edit("camera.json", format="orion-demo/2"),
                                         "camera.json: format"),
    "camera X_WC not 4x4": (_json_edit("camera.json", X_WC=[[1, 0], [0, 1]]), "camera.json: X_WC"),
    "camera.json an array": (lambda d: (d / "camera.json").write_text("[1, 2]"), "camera.json"),
    "camera.json NaN text": (lambda d: (d / "camera.json").write_text(
        (d / "camera.json").read_text().replace("14.0", "NaN")), "camera.json"),
    "camera.json Latin-1": (lambda d: (d / "camera.json").write_bytes(
        b'{"format": "orion-demo/1", "note": "caf\xe9"}'), "camera.json: not UTF-8"),
    "camera.json 5000 deep": (lambda d: (d / "camera.json").write_text("[" * 5000 + "]" * 5000),
                              "camera.json: nested"),
    "meta objects a string": (_json_edit("meta.json", objects="blue mug"), "meta.json: objects"),
    "meta.json a folder": (lambda d: ((d / "meta.json").unlink(), (d / "meta.json").mkdir()),
                           "meta.json"),
    "gt frames not the video's": (_json_edit("gt.json", frames=N + 1), "gt.json: frames"),
    "gt objects a list": (_json_edit("gt.json", objects=[]), "gt.json: objects"),
    "gt step target unknown": (_json_edit("gt.json", steps=[{**GT["steps"][0], "target": "cup"}]),
                               "gt.json: steps[0].target"),
    "gt grip_closed too short": (_json_edit("gt.json", hand={"grip_closed": [False]}),
                                 "gt.json: hand.grip_closed"),
    "gt event past the video": (_json_edit("gt.json", steps=[{**GT["steps"][0], "grasp_frame": 10**9}]),
                                "gt.json: steps[0].grasp_frame"),
    "frame named in other digits": (lambda d: (d / "rgb/000002.png").rename(d / "rgb/٠٠٠٠٠٢.png"),
                                    "unexpected files"),
    "depth a file": (lambda d: (shutil.rmtree(d / "depth"), (d / "depth").write_bytes(b"x")),
                     "depth: not a folder"),
    "rgb frame of another size": (lambda d: cv2.imwrite(str(d / "rgb/000001.png"),
                                                        np.zeros((H, W + 1, 3), np.uint8)),
                                  "000001.png: size"),
    "rgb frame not a PNG": (lambda d: (d / "rgb/000000.png").write_bytes(b"GIF89a" + bytes(40)),
                            "000000.png: not a PNG"),
    "rgb/ and rgb.mp4": (lambda d: (d / "rgb.mp4").write_bytes(b""), "both rgb/ and rgb.mp4"),
}


@pytest.mark.parametrize("case", sorted(BAD_FOLDERS))
def test_bad_folder_is_one_error(template, tmp_path, case):
    spoil, needle = BAD_FOLDERS[case]
    demo = _spoil(template, tmp_path, spoil)
    with pytest.raises(DemoFormatError) as info:
        validate_demo(demo)
    assert_one_error(info.value, needle)


def test_lazy_read_checks_the_header_before_decoding(template, tmp_path):
    demo_dir = _spoil(template, tmp_path, lambda d: None)
    demo = open_demo(demo_dir, check_all_frames=False)
    cv2.imwrite(str(demo_dir / "rgb/000002.png"), np.zeros((4 * H, 4 * W, 3), np.uint8))
    with pytest.raises(DemoFormatError, match="000002.png: size 64x48"):
        demo.rgb(2)


# --- the writer ------------------------------------------------------------------

def test_writer_refuses_bad_meta_and_gt_and_leaves_nothing(tmp_path):
    for name, data, needle in (("meta.json", {"objects": "mug"}, "meta.json: objects"),
                               ("meta.json", {"note": float("nan")}, "cannot be written as JSON"),
                               ("gt.json", {**GT, "frames": 0}, "gt.json: frames"),
                               ("gt.json", {**GT, "frames": N + 1}, "gt.json: frames")):
        with pytest.raises(DemoFormatError) as info, \
                DemoWriter(tmp_path / "demo", CAMERA, with_depth=False) as w:
            for _ in range(N):
                w.add_frame(np.zeros((H, W, 3), np.uint8))
            w.write_json(name, data)
        assert_one_error(info.value, needle)
        assert list(tmp_path.iterdir()) == []


def test_overwrite_replaces_only_demo_folders_and_leaves_no_backup(tmp_path):
    make_demo(tmp_path / "demo")
    make_demo(tmp_path / "demo", depth=False, overwrite=True)
    assert not open_demo(tmp_path / "demo").has_depth
    assert sorted(p.name for p in tmp_path.iterdir()) == ["demo"]  # no .demo.old-PID
    (tmp_path / "theirs").mkdir()
    (tmp_path / "theirs/notes.txt").write_text("keep me")
    with pytest.raises(OrionError, match="not a demo folder written by orion_drake"):
        make_demo(tmp_path / "theirs", overwrite=True)
    assert (tmp_path / "theirs/notes.txt").read_text() == "keep me"
    (tmp_path / "file").write_text("x")
    with pytest.raises(OrionError, match="is a file, not a folder"):
        make_demo(tmp_path / "file" / "demo")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["demo", "file", "theirs"]


# --- importers -------------------------------------------------------------------

@pytest.mark.parametrize("kw, needle", [
    ({"fps": 0}, "--fps"), ({"fps": -5.0}, "--fps"), ({"fps": float("nan")}, "--fps"),
    ({"fps": float("inf")}, "--fps"), ({"intrinsics": (-1, -1, 0, 0)}, "--intrinsics"),
    ({"intrinsics": (float("nan"), 1, 1, 1)}, "--intrinsics"),
    ({"intrinsics": (10, 10, float("inf"), 1)}, "--intrinsics"),
    ({"hfov_deg": float("nan")}, "--fov-deg")])
def test_import_mp4_refuses_bad_camera_flags(tmp_path, kw, needle):
    src = make_mp4(tmp_path / "in.mp4")
    with pytest.raises(OrionError) as info:
        import_mp4(src, tmp_path / "demo", **kw)
    assert_one_error(info.value, needle)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["in.mp4"]


def test_import_never_replaces_its_input(tmp_path):
    src = make_mp4(tmp_path / "in.mp4")
    before = src.read_bytes()
    for out in (src, tmp_path):
        with pytest.raises(OrionError, match="input video"):
            import_mp4(src, out, overwrite=True)
    r3d = make_r3d(tmp_path / "rec.r3d")
    with pytest.raises(OrionError, match="input recording"):
        import_r3d(r3d, r3d, overwrite=True)
    assert src.read_bytes() == before and r3d.is_file()


def test_r3d_import_round_trip(tmp_path):
    import_r3d(make_r3d(tmp_path / "rec.r3d"), tmp_path / "demo")
    demo = open_demo(tmp_path / "demo")
    assert demo.num_frames == 2 and demo.depth(1)[3, 3] == pytest.approx(0.8, abs=1e-3)


def _lzfse(n_bytes: int) -> bytes:
    import liblzfse

    return liblzfse.compress(bytes(n_bytes))


BAD_R3D = {
    "not a zip": (lambda p: p.write_bytes(b"PK\x03\x04 not really"), "not a Record3D"),
    "truncated": (lambda p: p.write_bytes(make_r3d(p).read_bytes()[:300]), "rec.r3d"),
    "metadata not UTF-8": (lambda p: make_r3d(p, metadata=b'{"w": 16, "name": "\xff\xfe"}'),
                           "metadata: not UTF-8"),
    "metadata NaN": (lambda p: make_r3d(p, metadata=b'{"w": NaN}'), "metadata: not valid JSON"),
    "metadata w a string": (lambda p: make_r3d(p, metadata=json.dumps(
        {"w": "16", "h": H, "dw": 8, "dh": 6, "fps": 30, "K": [1] * 9}).encode()), "metadata: w"),
    "metadata K of zero focal length": (lambda p: make_r3d(p, metadata=json.dumps(
        {"w": W, "h": H, "dw": 8, "dh": 6, "fps": 30, "K": [0.0] * 9}).encode()), "metadata"),
    "metadata fps 0": (lambda p: make_r3d(p, metadata=json.dumps(
        {"w": W, "h": H, "dw": 8, "dh": 6, "fps": 0, "K": [1] * 9}).encode()), "metadata: fps"),
    "jpeg of another size": (lambda p: make_r3d(p, jpg_size=(64, 48)), "size 64x48 differs"),
    "depth of another size": (lambda p: make_r3d(p, depth_size=(9, 6)), "rgbd/0.depth"),
    "depth not LZFSE": (lambda p: make_r3d(p, depth_bytes=b"\x00" * 192), "not a whole LZFSE stream"),
    "depth inflating to 16 MB": (lambda p: make_r3d(p, depth_bytes=_lzfse(16 * 2 ** 20)),
                                 "decompresses to 16777216 bytes"),
    "frame without depth": (lambda p: make_r3d(p, extra=[("rgbd/2.jpg", b"\xff\xd8")]),
                            "missing rgbd/2.depth"),
    "frames with a gap": (lambda p: make_r3d(p, extra=[("rgbd/5.jpg", b""), ("rgbd/5.depth", b"")]),
                          "rgbd/2.jpg is missing"),
    "frame numbered twice": (lambda p: make_r3d(p, extra=[("rgbd/01.jpg", b"")]), "same frame"),
    "member inflating past the cap": (lambda p: make_r3d(p, extra=[("rgbd/0.conf", bytes(65 * 2 ** 20))]),
                                      None),
}


@pytest.mark.parametrize("case", sorted(BAD_R3D))
def test_bad_r3d_is_one_error_and_writes_nothing(tmp_path, case, monkeypatch):
    import liblzfse

    build, needle = BAD_R3D[case]
    build(tmp_path / "rec.r3d")
    monkeypatch.setattr(liblzfse, "decompress", _no_decompress_beyond(liblzfse.decompress))
    try:
        import_r3d(tmp_path / "rec.r3d", tmp_path / "demo")
    except OrionError as e:
        assert_one_error(e, needle or "rec.r3d")
    else:
        assert needle is None  # An unknown member, however large, is never read.
    if needle is not None:
        assert sorted(p.name for p in tmp_path.iterdir()) == ["rec.r3d"]


def _no_decompress_beyond(decompress):
    def bounded(data):
        declared = lzfse_raw_size(data)
        assert declared is not None and declared <= importers.MAX_R3D_MEMBER_BYTES
        return decompress(data)
    return bounded


def test_r3d_members_are_read_with_bounded_reads(tmp_path, monkeypatch):
    # A 100 kB archive whose metadata inflates to 100 MB: refused from the size it states.
    path = tmp_path / "bomb.r3d"
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as z, z.open("metadata", "w") as f:
        for _ in range(100):
            f.write(bytes(2 ** 20))
    assert path.stat().st_size < 400_000
    with pytest.raises(DemoFormatError, match="metadata: 104857600 bytes uncompressed"):
        import_r3d(path, tmp_path / "demo")
    # One whose central directory understates a member: the read stops at the stated size.
    path = make_r3d(tmp_path / "liar.r3d")
    data = bytearray(path.read_bytes())
    with zipfile.ZipFile(path) as z:
        info = z.getinfo("metadata")
    at = data.index(b"PK\x01\x02")  # The central directory's first entry: metadata.
    data[at + 24:at + 28] = (info.file_size - 10).to_bytes(4, "little")
    path.write_bytes(bytes(data))
    with pytest.raises(DemoFormatError, match="metadata"):
        import_r3d(path, tmp_path / "demo")
    # The frame and total caps are module constants.
    monkeypatch.setattr(importers, "MAX_R3D_FRAMES", 1)
    with pytest.raises(DemoFormatError, match="2 frames, more than the 1"):
        import_r3d(make_r3d(tmp_path / "long.r3d"), tmp_path / "demo")
    monkeypatch.setattr(importers, "MAX_R3D_FRAMES", 10)
    monkeypatch.setattr(importers, "MAX_R3D_TOTAL_BYTES", 500)
    with pytest.raises(DemoFormatError, match="uncompressed bytes an import reads"):
        import_r3d(make_r3d(tmp_path / "big.r3d"), tmp_path / "demo")
    assert not (tmp_path / "demo").exists() and not list(tmp_path.glob(".*"))


def test_header_readers_without_decoding():
    import liblzfse

    for n in (0, 100, 196608, 3 * 2 ** 20):
        blob = liblzfse.compress(np.arange(n, dtype=np.uint8).tobytes())
        assert lzfse_raw_size(blob) == n and lzfse_raw_size(blob[:-1]) is None
    assert lzfse_raw_size(b"bvx2") is None and lzfse_raw_size(b"") is None
    assert jpeg_size(cv2.imencode(".jpg", np.zeros((H, W, 3), np.uint8))[1].tobytes()) == (W, H)
    assert jpeg_size(b"\xff\xd8\xff\xda") is None and jpeg_size(b"GIF89a") is None


# --- the contact sheet -------------------------------------------------------------

def test_contact_sheet_is_bounded_and_written_whole(template, tmp_path):
    demo = open_demo(template)
    with pytest.raises(OrionError, match="--columns"):
        contact_sheet(demo, 2000, 2000)
    sheet = contact_sheet(demo, 2, 2)
    assert sheet.shape[1] == 2 * 320
    (tmp_path / "dir.png").mkdir()
    (tmp_path / "file").write_text("x")
    for out in (tmp_path / "dir.png", tmp_path / "file" / "sheet.png"):
        with pytest.raises(OrionError, match="--out"):
            write_sheet(out, sheet)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["dir.png", "file"]
    assert list((tmp_path / "dir.png").iterdir()) == []


# --- the command line: a corpus of bad input ----------------------------------------

def _copy_demo(template: Path, d: Path) -> Path:
    shutil.copytree(template, d / "demo")
    return d / "demo"


def _cli_cases(template: Path, mp4: Path) -> dict:
    """Case name -> builder(folder) -> argv; every case is refused."""
    def with_demo(spoil, *args):
        def build(d):
            demo = _copy_demo(template, d)
            spoil(demo)
            return [*args[:1], str(demo), *args[1:]]
        return build

    def import_mp4_with(*flags, out="demo"):
        def build(d):
            shutil.copy(mp4, d / "in.mp4")
            (d / "file").write_text("x")
            (d / "theirs").mkdir(exist_ok=True)
            (d / "theirs/notes.txt").write_text("keep")
            return ["import", str(d / "in.mp4"), "--out", str(d / out), *flags]
        return build

    def import_r3d_with(spoil, *flags):
        def build(d):
            spoil(d / "rec.r3d")
            return ["import", str(d / "rec.r3d"), "--out", str(d / "demo"), *flags]
        return build

    cases = {f"validate: {k}": with_demo(spoil, "validate") for k, (spoil, _) in BAD_FOLDERS.items()
             if k in ("camera fx negative", "camera.json NaN text", "camera.json Latin-1",
                      "camera.json 5000 deep", "meta objects a string", "gt frames not the video's",
                      "frame named in other digits", "depth a file")}
    cases |= {
        "import --fps 0": import_mp4_with("--fps", "0"),
        "import --fps -5": import_mp4_with("--fps", "-5"),
        "import --fps nan": import_mp4_with("--fps", "nan"),
        "import --intrinsics -1,-1,0,0": import_mp4_with("--intrinsics", "-1,-1,0,0"),
        "import --intrinsics nan,...": import_mp4_with("--intrinsics", "nan,14,7.5,5.5"),
        "import --intrinsics three numbers": import_mp4_with("--intrinsics", "14,14,7"),
        "import --out the input": import_mp4_with("--overwrite", out="in.mp4"),
        "import --out not a demo --overwrite": import_mp4_with("--overwrite", out="theirs"),
        "import --out under a file": import_mp4_with(out="file/demo"),
        "import r3d metadata not UTF-8": import_r3d_with(BAD_R3D["metadata not UTF-8"][0]),
        "import r3d truncated": import_r3d_with(BAD_R3D["truncated"][0]),
        "import r3d jpeg of another size": import_r3d_with(BAD_R3D["jpeg of another size"][0]),
        "import r3d --fps": import_r3d_with(make_r3d, "--fps", "30"),
        "show --columns 2000 --rows 2000": with_demo(lambda d: None, "show", "--out",
                                                     "sheet.png", "--columns", "2000", "--rows", "2000"),
        "synth --seed -1": lambda d: ["synth", "--seed", "-1", "--out", str(d / "demo")],
        "synth --out under a file": lambda d: ((d / "file").write_text("x"),
                                               ["synth", "--out", str(d / "file/demo")])[1],
        "an argument argparse refuses": lambda d: ["show", "--rows", "many"],
    }
    for name, target in (("show --out an existing folder", "dir.png"),
                         ("show --out under a file", "file/sheet.png")):
        def build(d, target=target):
            demo = _copy_demo(template, d)
            (d / "dir.png").mkdir()
            (d / "file").write_text("x")
            return ["show", str(demo), "--out", str(d / target)]
        cases[name] = build
    return cases


def _run_case(name, build, root: Path, logs: Path):
    d = root / f"case{abs(hash(name))}"
    d.mkdir()
    args = build(d)
    before = snapshot(d)
    proc = subprocess.run([sys.executable, "-m", "orion_drake.demo", *args], check=False,
                          capture_output=True, text=True, cwd=d,
                          env={**os.environ, "ORION_DRAKE_LOGS": str(logs)})
    lines = proc.stderr.strip().splitlines()
    problems = []
    if proc.returncode != 2:
        problems.append(f"exit status {proc.returncode}")
    if len(lines) != 1 or not lines[0].startswith("error:") or "Traceback" in proc.stderr:
        problems.append(f"stderr {proc.stderr!r}")
    if snapshot(d) != before:
        problems.append(f"files changed: {sorted(set(snapshot(d)) ^ set(before))}")
    return name, problems, proc.stderr.strip()


def test_cli_corpus_of_bad_input(template, tmp_path):
    mp4 = make_mp4(tmp_path / "source.mp4")
    cases = _cli_cases(template, mp4)
    root, logs = tmp_path / "cases", tmp_path / "logs"
    root.mkdir()
    with ThreadPoolExecutor(max_workers=3) as pool:
        results = list(pool.map(lambda kv: _run_case(*kv, root, logs), sorted(cases.items())))
    failures = {name: (problems, err) for name, problems, err in results if problems}
    assert not failures, failures
    assert len(results) == len(cases) >= 25 and not logs.exists()


def test_cli_overwrite_replaces_a_demo_folder_without_leftovers(template, tmp_path):
    make_mp4(tmp_path / "in.mp4")
    _copy_demo(template, tmp_path)
    proc = subprocess.run([sys.executable, "-m", "orion_drake.demo", "import", "in.mp4", "--out",
                           "demo", "--overwrite"], check=False, capture_output=True, text=True,
                          cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert open_demo(tmp_path / "demo").num_frames == 6
    assert sorted(p.name for p in tmp_path.iterdir()) == ["demo", "in.mp4"]
