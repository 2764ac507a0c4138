"""The orion-demo/1 format: round trips, importers, and clear errors."""

import json
import subprocess
import sys
import zipfile

import cv2
import numpy as np
import pytest

from orion_drake.importers import import_mp4, import_r3d
from orion_drake.video import (
    CameraInfo,
    DemoFormatError,
    DemoWriter,
    encode_depth,
    open_demo,
    validate_demo,
)

W, H = 64, 48
CAMERA = CameraInfo(width=W, height=H, fx=60.0, fy=61.0, cx=31.5, cy=23.5, fps=30.0,
                    depth_scale=0.001)


def _frames(n, seed=0):
    rng = np.random.default_rng(seed)
    rgb = rng.integers(0, 256, size=(n, H, W, 3), dtype=np.uint8)
    depth = rng.uniform(0.3, 2.0, size=(n, H, W)).astype(np.float32)
    depth[:, :4, :4] = 0.0  # no reading
    return rgb, depth


def _write_demo(path, n=5, depth=True, gt=True):
    rgb, d = _frames(n)
    with DemoWriter(path, CAMERA, with_depth=depth) as w:
        for i in range(n):
            w.add_frame(rgb[i], d[i] if depth else None)
        w.write_json("meta.json", {"objects": ["blue mug"], "description": "test"})
        if gt:
            w.write_json("gt.json", {
                "frames": n, "objects": {"mug": {"X_WO": [np.eye(4).ravel().tolist()] * n}},
                "steps": [{"target": "mug", "reference": None, "motion_start_frame": 1,
                           "motion_end_frame": 3, "grasp_frame": 1, "release_frame": 4}],
                "hand": {"grip_closed": [False] * n}})
    return rgb, d


def test_round_trip_rgbd(tmp_path):
    rgb, depth = _write_demo(tmp_path / "demo")
    demo = open_demo(tmp_path / "demo")
    assert demo.num_frames == 5 and demo.has_depth and demo.fps == 30.0
    assert demo.camera == CameraInfo.from_json(json.loads((tmp_path / "demo/camera.json").read_text()),
                                               "camera.json", True)
    np.testing.assert_allclose(demo.camera.K, [[60, 0, 31.5], [0, 61, 23.5], [0, 0, 1]])
    for i, frame_rgb, frame_depth in demo.frames():
        np.testing.assert_array_equal(frame_rgb, rgb[i])
        np.testing.assert_allclose(frame_depth, encode_depth(depth[i], 0.001) * np.float32(0.001), atol=1e-6)
        np.testing.assert_allclose(frame_depth[4:, 4:], depth[i][4:, 4:], atol=5.1e-4)
        assert frame_depth[0, 0] == 0.0
    assert demo.meta["objects"] == ["blue mug"]
    assert demo.gt["steps"][0]["grasp_frame"] == 1
    assert validate_demo(tmp_path / "demo")["frames"] == 5
    assert [p.name for p in tmp_path.iterdir()] == ["demo"]  # no temporary left


def test_round_trip_rgb_only_and_lazy_access(tmp_path):
    rgb, _ = _write_demo(tmp_path / "demo", depth=False, gt=False)
    demo = open_demo(tmp_path / "demo")
    assert not demo.has_depth and demo.gt is None
    np.testing.assert_array_equal(demo.rgb(3), rgb[3])
    np.testing.assert_array_equal(demo.rgb(-1), rgb[4])
    with pytest.raises(DemoFormatError, match="RGB-only"):
        demo.depth(0)
    with pytest.raises(IndexError):
        demo.rgb(5)


def test_failed_write_leaves_nothing(tmp_path):
    with pytest.raises(RuntimeError):
        with DemoWriter(tmp_path / "demo", CAMERA, with_depth=False) as w:
            w.add_frame(np.zeros((H, W, 3), np.uint8))
            raise RuntimeError("interrupted")
    assert list(tmp_path.iterdir()) == []


def _mp4(path, n=12, size=(W, H)):
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), 30.0, size)
    assert writer.isOpened()
    for i in range(n):
        frame = np.zeros((size[1], size[0], 3), np.uint8)
        frame[:, : (i * 5) % size[0]] = (0, 128, 255)
        writer.write(frame)
    writer.release()
    return path


def test_mp4_import_and_lazy_read(tmp_path):
    src = _mp4(tmp_path / "in.mp4")
    import_mp4(src, tmp_path / "demo", hfov_deg=60.0)
    demo = open_demo(tmp_path / "demo")
    assert demo.num_frames == 12 and not demo.has_depth
    assert demo.camera.fx == pytest.approx(0.5 * W / np.tan(np.radians(30)))
    assert (tmp_path / "demo" / "rgb.mp4").is_file()
    # Random access and sequential access agree.
    later = demo.rgb(7)
    seq = [demo.rgb(i) for i in range(12)]
    np.testing.assert_array_equal(later, seq[7])
    assert abs(int(seq[7][0, 0, 0]) - 255) < 40  # orange in RGB order
    import_mp4(src, tmp_path / "demo2", intrinsics=(50.0, 51.0, 30.0, 20.0))
    assert open_demo(tmp_path / "demo2").camera.fy == 51.0


def _r3d(path, n=3, w=64, h=48, dw=16, dh=12):
    import liblzfse

    K = np.array([[58.0, 0.0, 31.0], [0.0, 59.0, 22.0], [0.0, 0.0, 1.0]])
    depths = []
    with zipfile.ZipFile(path, "w") as z:
        z.writestr("metadata", json.dumps({"w": w, "h": h, "dw": dw, "dh": dh, "fps": 30,
                                           "K": K.T.ravel().tolist()}))  # column-major
        for i in range(n):
            colour = np.full((h, w, 3), 40 * (i + 1), np.uint8)
            z.writestr(f"rgbd/{i}.jpg", cv2.imencode(".jpg", colour)[1].tobytes())
            depth = np.linspace(0.5, 1.5, dw * dh, dtype=np.float32).reshape(dh, dw) + 0.1 * i
            depth[0, 0] = np.nan
            depths.append(depth)
            z.writestr(f"rgbd/{i}.depth", liblzfse.compress(depth.tobytes()))
    return K, depths


def test_r3d_import(tmp_path):
    K, depths = _r3d(tmp_path / "rec.r3d")
    import_r3d(tmp_path / "rec.r3d", tmp_path / "demo")
    demo = open_demo(tmp_path / "demo")
    assert demo.num_frames == 3 and demo.has_depth
    np.testing.assert_allclose(demo.camera.K, K)  # transposed back from column-major
    d = demo.depth(1)
    assert d.shape == (48, 64)
    # Nearest-neighbour alignment: each depth pixel covers a 4x4 colour block.
    np.testing.assert_allclose(d[4 * 5 + 1, 4 * 7 + 2], depths[1][5, 7], atol=6e-4)
    assert d[0, 0] == 0.0  # NaN -> no reading
    assert abs(int(demo.rgb(2)[10, 10, 0]) - 120) < 5


def test_r3d_bad_archives(tmp_path):
    (tmp_path / "junk.r3d").write_bytes(b"not a zip")
    with pytest.raises(DemoFormatError, match="junk.r3d"):
        import_r3d(tmp_path / "junk.r3d", tmp_path / "demo")
    with zipfile.ZipFile(tmp_path / "nometa.r3d", "w") as z:
        z.writestr("rgbd/0.jpg", b"")
    with pytest.raises(DemoFormatError, match="metadata"):
        import_r3d(tmp_path / "nometa.r3d", tmp_path / "demo")
    assert not (tmp_path / "demo").exists()


# --- errors -----------------------------------------------------------------

def test_missing_camera_json(tmp_path):
    _write_demo(tmp_path / "demo")
    (tmp_path / "demo/camera.json").unlink()
    with pytest.raises(DemoFormatError, match=r"camera\.json"):
        open_demo(tmp_path / "demo")


@pytest.mark.parametrize("field", ["width", "height", "fx", "fy", "cx", "cy", "fps", "depth_scale", "format"])
def test_missing_camera_field(tmp_path, field):
    _write_demo(tmp_path / "demo")
    path = tmp_path / "demo/camera.json"
    data = json.loads(path.read_text())
    del data[field]
    path.write_text(json.dumps(data))
    with pytest.raises(DemoFormatError, match=rf"camera\.json: {field}: "):
        open_demo(tmp_path / "demo")


def test_frame_count_mismatch(tmp_path):
    _write_demo(tmp_path / "demo")
    (tmp_path / "demo/depth/000004.png").unlink()
    with pytest.raises(DemoFormatError, match="4 depth frames but 5 rgb"):
        open_demo(tmp_path / "demo")


def test_frame_size_mismatch(tmp_path):
    _write_demo(tmp_path / "demo")
    cv2.imwrite(str(tmp_path / "demo/depth/000002.png"), np.zeros((H, W + 2), np.uint16))
    with pytest.raises(DemoFormatError, match="000002.png.*size"):
        open_demo(tmp_path / "demo")


def test_depth_not_16_bit(tmp_path):
    _write_demo(tmp_path / "demo")
    cv2.imwrite(str(tmp_path / "demo/depth/000001.png"), np.zeros((H, W), np.uint8))
    with pytest.raises(DemoFormatError, match="000001.png.*16-bit"):
        open_demo(tmp_path / "demo")


def test_gap_in_frames(tmp_path):
    _write_demo(tmp_path / "demo", depth=False, gt=False)
    (tmp_path / "demo/rgb/000002.png").unlink()
    with pytest.raises(DemoFormatError, match="000002.png is missing"):
        open_demo(tmp_path / "demo")


def test_empty_video(tmp_path):
    _write_demo(tmp_path / "demo", depth=False, gt=False)
    for f in (tmp_path / "demo/rgb").iterdir():
        f.unlink()
    with pytest.raises(DemoFormatError, match="empty"):
        open_demo(tmp_path / "demo")


def test_unreadable_mp4(tmp_path):
    (tmp_path / "broken.mp4").write_bytes(b"\x00\x00\x00\x18ftypmp42" + b"garbage" * 100)
    with pytest.raises(DemoFormatError, match="broken.mp4"):
        import_mp4(tmp_path / "broken.mp4", tmp_path / "demo")
    assert not (tmp_path / "demo").exists()


def _cli(*args, cwd):
    return subprocess.run([sys.executable, "-m", "orion_drake.demo", *map(str, args)],
                          capture_output=True, text=True, cwd=cwd)


def test_cli_errors_exit_2_without_traceback(tmp_path):
    (tmp_path / "broken.mp4").write_bytes(b"garbage")
    _write_demo(tmp_path / "nocam")
    (tmp_path / "nocam/camera.json").unlink()
    cases = [
        (("import", tmp_path / "broken.mp4", "--out", tmp_path / "out1"), "broken.mp4"),
        (("validate", tmp_path / "nocam"), "camera.json"),
        (("show", tmp_path / "nocam", "--out", tmp_path / "sheet.png"), "camera.json"),
        (("import", tmp_path / "none.r3d", "--out", tmp_path / "out2"), "none.r3d"),
    ]
    for args, needle in cases:
        proc = _cli(*args, cwd=tmp_path)
        assert proc.returncode == 2, (args, proc.stderr)
        assert "Traceback" not in proc.stderr
        assert needle in proc.stderr and len(proc.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "out1").exists() and not (tmp_path / "sheet.png").exists()
    assert not list(tmp_path.glob(".*tmp*"))


def test_cli_import_show_validate(tmp_path):
    src = _mp4(tmp_path / "in.mp4")
    assert _cli("import", src, "--out", tmp_path / "demo", cwd=tmp_path).returncode == 0
    proc = _cli("validate", tmp_path / "demo", cwd=tmp_path)
    assert proc.returncode == 0 and json.loads(proc.stdout)["frames"] == 12
    assert _cli("show", tmp_path / "demo", "--out", tmp_path / "sheet.png", cwd=tmp_path).returncode == 0
    sheet = cv2.imread(str(tmp_path / "sheet.png"))
    assert sheet is not None and sheet.shape[1] == 4 * 320
