"""Lens calibration on the emulator's camera with a strong barrel distortion: board views rendered
through the same lens model, the recovered model, and the tracked positions of a ball grid."""

import json

import cv2
import numpy as np
import pytest

from shapeball_env.cli import main
from shapeball_env.hardware.calibration import calibrate_homography
from shapeball_env.hardware.emulator.board_views import board_views
from shapeball_env.hardware.emulator.camera_model import CameraModel
from shapeball_env.hardware.hardware_config import load_hardware_config
from shapeball_env.hardware.lens_calibration import Board, calibrate_lens
from shapeball_env.hardware.tracker import BallTracker, default_range

# barrel distortion: a point at the image corner moves 35 image pixels, the display's corners 0.45 pixel
STRONG = [-0.32, 0.10, 0.0, 0.0, 0.0]
GRID = np.stack(np.meshgrid(np.linspace(0.5, 9.5, 7), np.linspace(0.5, 9.5, 7)), -1).reshape(-1, 2)


@pytest.fixture(scope="module")
def camera():
    return CameraModel(10, 10, 60.0, 20.0, dist_coeffs=STRONG, noise_std=2.0, seed=1)


def tracked_grid_error(cam, K, D) -> np.ndarray:
    """Distance (display pixels) between each grid ball's tracked and true position, with the
    homography calibrated from the markers through the lens model (K, D), or without one (None)."""
    H, _, _ = calibrate_homography(cam.render(np.zeros((0, 2)), np.zeros(0), [], np.zeros(0, bool)), 10, 10, None, K, D)
    errors = []
    for p in GRID:
        tracker = BallTracker(
            [default_range("orange")],
            H,
            cam.ball_area_px(),
            52.0,
            20.0,
            camera_xy_px=cam.camera_xy_px,
            camera_height_mm=1000.0,
            camera_matrix=K,
            dist_coeffs=D,
        )
        tracker.update(cam.render(p[None], np.zeros(1), ["orange"], np.ones(1, bool)))
        errors.append(np.linalg.norm(tracker.positions[0] - p))
    return np.array(errors)


@pytest.mark.parametrize("spec", ["checkerboard:9x7:25", "charuco:7x5:30:22"])
def test_recovered_lens_model_brings_the_tracked_ball_grid_within_0_05_pixel(camera, spec):
    board = Board.parse(spec)
    views = [v for v in (board.detect(f) for f in board_views(camera, board, 15)) if v is not None]
    assert len(views) >= 12
    lens = calibrate_lens(views, (camera.width, camera.height))
    assert lens.rms_px < 0.3  # image pixels
    assert np.allclose(lens.camera_matrix, camera.camera_matrix, rtol=0.01, atol=3.0)
    with_lens = tracked_grid_error(camera, lens.camera_matrix, lens.dist_coeffs)
    without = tracked_grid_error(camera, None, None)
    assert with_lens.max() < 0.05, with_lens.max()  # display pixels
    assert without.max() > 0.15, without.max()  # the homography alone cannot remove the distortion


def test_board_specs_are_checked():
    assert Board.parse("charuco:7x5:30:22:DICT_5X5_100").dictionary == "DICT_5X5_100"
    for bad in ("checkerboard:9:25", "chess:9x7:25", "charuco:7x5:30", "charuco:7x5:30:40", "checkerboard:2x7:25"):
        with pytest.raises(ValueError, match="board"):
            Board.parse(bad)
    with pytest.raises(ValueError, match="at least 3 views"):
        calibrate_lens([], (480, 400))


def test_calibrate_intrinsics_writes_the_lens_model_into_the_config(camera, tmp_path, capsys):
    board = Board.parse("checkerboard:9x7:25")
    paths = []
    for k, frame in enumerate(board_views(camera, board, 12)):
        paths.append(str(tmp_path / f"view{k}.png"))
        cv2.imwrite(paths[-1], frame)
    base, out = tmp_path / "base.json", tmp_path / "lens.json"
    base.write_text(json.dumps({"serial": {"port": "/dev/ttyACM0"}}))
    assert (
        main(
            [
                "calibrate",
                "--intrinsics",
                "--board",
                "checkerboard:9x7:25",
                "--images",
                *paths,
                "--base",
                str(base),
                "--out",
                str(out),
            ]
        )
        == 0
    )
    report = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert report["views"] >= 10 and report["rms_px"] < 0.3 and report["image_size"] == [480, 400]
    cfg = load_hardware_config(out)
    assert cfg.serial.port == "/dev/ttyACM0" and cfg.camera.lens_image_size == [480, 400]
    assert np.allclose(cfg.camera.camera_matrix, camera.camera_matrix, rtol=0.01, atol=3.0)
    assert tracked_grid_error(camera, np.array(cfg.camera.camera_matrix), np.array(cfg.camera.dist_coeffs)).max() < 0.05


def test_calibrate_intrinsics_with_too_few_views_says_why(tmp_path, capsys):
    blank = str(tmp_path / "blank.png")
    cv2.imwrite(blank, np.full((400, 480, 3), 128, np.uint8))
    assert main(["calibrate", "--intrinsics", "--images", blank, "--out", str(tmp_path / "o.json")]) == 1
    assert "needs the board in at least 3 views" in capsys.readouterr().err.strip().splitlines()[-1]


def test_frames_of_another_size_than_the_lens_model_are_refused(make_emulator, emulator_host_config):
    from shapeball_env.display import BallSpec
    from shapeball_env.hardware.camera import CameraError
    from shapeball_env.hardware.hardware_display import HardwareDisplay

    emu = make_emulator(start_px=[[5.0, 5.0]], k1=-0.1)
    cfg = emulator_host_config(emu, reset={"mode": "none"}, camera={"lens_image_size": [640, 480]})
    d = HardwareDisplay(cfg, [BallSpec("orange")])
    try:
        with pytest.raises(CameraError, match="480x400 frames but the lens model was calibrated at 640x480"):
            d.reset(np.array([[5.0, 5.0]]))
    finally:
        d.close()


def test_homography_calibration_through_the_lens_model_and_the_hint_without_one(camera, tmp_path, capsys):
    board = Board.parse("charuco:7x5:30:22")
    views = [v for v in (board.detect(f) for f in board_views(camera, board, 15)) if v is not None]
    lens = calibrate_lens(views, (camera.width, camera.height))
    base = tmp_path / "lens.json"
    base.write_text(
        json.dumps(
            {
                "camera": {
                    "camera_matrix": lens.camera_matrix.tolist(),
                    "dist_coeffs": lens.dist_coeffs.tolist(),
                    "lens_image_size": [480, 400],
                }
            }
        )
    )
    still = str(tmp_path / "display.png")
    cv2.imwrite(still, camera.render(np.array([[2.0, 8.0]]), np.zeros(1), ["orange"], np.ones(1, bool)))
    for args, hint in (([], True), (["--base", str(base)], False)):
        assert main(["calibrate", "--image", still, "--out", str(tmp_path / "cal.json"), *args]) == 0
        out, err = capsys.readouterr()
        assert ("calibrate it first (--intrinsics)" in err) == hint, err
    ball = np.array(json.loads(out.strip().splitlines()[-1])["balls"]["orange"])
    assert np.linalg.norm(ball - [2.0, 8.0]) < 0.2  # before parallax correction (0.1 pixel here)


@pytest.mark.parametrize(
    "config, why",
    [
        ({"camera": {"camera_matrix": np.eye(3).tolist()}}, "go together"),
        ({"camera": {"camera_matrix": [[1, 0], [0, 1]], "dist_coeffs": [0, 0, 0, 0]}}, "must be 3x3"),
        ({"camera": {"camera_matrix": np.eye(3).tolist(), "dist_coeffs": [0, 0, 0]}}, "4, 5, 8, 12 or 14 entries"),
        ({"camera": {"lens_image_size": [640]}}, r"\[width, height\]"),
        ({"lockstep_frames": -1}, "lockstep_frames must be >= 0"),
    ],
)
def test_bad_lens_fields_are_config_errors(config, why):
    from shapeball_env.hardware.hardware_config import ConfigError

    with pytest.raises(ConfigError, match=why):
        load_hardware_config(config)


def test_checkerboard_detection_asks_opencv_for_its_exhaustive_accurate_search(camera, monkeypatch):
    """The flags reach OpenCV as flags (a third positional argument would be its ``corners`` output)."""
    board = Board.parse("checkerboard:9x7:25")
    frame = next(iter(board_views(camera, board, 1)))
    seen = []
    real = cv2.findChessboardCornersSB

    def spy(*args, **kwargs):
        seen.append(kwargs.get("flags", args[3] if len(args) > 3 else 0))
        return real(*args, **kwargs)

    monkeypatch.setattr(cv2, "findChessboardCornersSB", spy)
    board.detect(frame)
    assert seen == [cv2.CALIB_CB_EXHAUSTIVE | cv2.CALIB_CB_ACCURACY]
