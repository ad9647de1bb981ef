"""Degenerate view sets are refused by the lens calibration (they fit a wrong lens with a low RMS);
a good set, repeats included, still calibrates."""

import json

import cv2
import numpy as np
import pytest

from shapeball_env.cli import main
from shapeball_env.hardware import lens_calibration as lc
from shapeball_env.hardware.emulator.board_views import board_pose, board_views
from shapeball_env.hardware.emulator.camera_model import CameraModel
from shapeball_env.hardware.lens_calibration import Board, calibrate_lens

SIZE = (480, 400)  # image pixels


@pytest.fixture(scope="module")
def camera():
    return CameraModel(10, 10, 60.0, 20.0, dist_coeffs=[-0.32, 0.10, 0.0, 0.0, 0.0], noise_std=2.0, seed=1)


@pytest.fixture(scope="module")
def board():
    return Board.parse("checkerboard:9x7:25")


@pytest.fixture(scope="module")
def views(camera, board):
    return [v for v in (board.detect(f) for f in board_views(camera, board, 15)) if v is not None]


def test_the_same_view_three_times_is_refused(views):
    with pytest.raises(ValueError, match=r"only 1 distinct pose"):
        calibrate_lens([views[3]] * 3, SIZE)


def test_near_duplicates_rendered_again_with_new_noise_count_once(camera, board):
    again = [v for v in (board.detect(f) for f in board_views(camera, board, 4)) if v is not None]
    more = [v for v in (board.detect(f) for f in board_views(camera, board, 4)) if v is not None]
    assert not np.array_equal(again[1][0], more[1][0])  # the camera's noise differs between renders
    with pytest.raises(ValueError, match=r"only 1 distinct pose"):
        calibrate_lens([again[1], more[1], again[1]], SIZE)


def test_views_that_cover_a_small_part_of_the_image_are_refused(camera, board):
    rng = np.random.default_rng(0)
    texture, to_board = board.image(1.0), board.texture_to_board(1.0)
    small = []
    for _ in range(8):  # a small board near the image centre, at varied tilts
        uv = (SIZE[0] / 2 + rng.uniform(-10, 10), SIZE[1] / 2 + rng.uniform(-10, 10))
        R, t = board_pose(camera, board, uv, rng.uniform(-0.45, 0.45, 3) * [1, 1, 0.5], fill=0.25)
        H = camera.camera_matrix @ np.column_stack([R[:, 0], R[:, 1], t]) @ to_board
        found = board.detect(camera.view_of_plane(texture, H / H[2, 2]))
        if found is not None:
            small.append(found)
    assert len(small) >= 6
    with pytest.raises(ValueError, match=r"cover \d+% of the image, at least 20% needed"):
        calibrate_lens(small, SIZE)


def test_face_on_views_covering_the_image_are_refused(camera, board):
    texture, to_board = board.image(1.0), board.texture_to_board(1.0)
    face_on = []
    for k in range(9):  # across the image, the board square to the optical axis (turned in its plane only)
        a, reach = 2 * np.pi * k / 8, 0.0 if k == 0 else 0.28
        uv = (SIZE[0] * (0.5 + reach * np.cos(a)), SIZE[1] * (0.5 + reach * np.sin(a)))
        R, t = board_pose(camera, board, uv, np.array([0.0, 0.0, 0.1 * k]))
        H = camera.camera_matrix @ np.column_stack([R[:, 0], R[:, 1], t]) @ to_board
        found = board.detect(camera.view_of_plane(texture, H / H[2, 2]))
        if found is not None:
            face_on.append(found)
    assert len(face_on) >= 5
    with pytest.raises(ValueError, match="face-on to the camera"):
        calibrate_lens(face_on, SIZE)


def test_a_fit_the_views_leave_uncertain_is_refused(views, monkeypatch):
    monkeypatch.setattr(lc, "DUPLICATE_PX", 0.0)  # let exact repeats past the pose checks
    monkeypatch.setattr(lc, "MIN_COVERAGE", 0.0)
    with pytest.raises(ValueError, match="leave the focal length and principal point uncertain"):
        calibrate_lens([views[3]] * 3, SIZE)


def test_a_good_set_with_repeats_calibrates_without_them(camera, views):
    lens = calibrate_lens(views + views[:3], SIZE)
    assert lens.views == len(views) and lens.duplicates == 3 and lens.coverage > 0.5
    assert np.allclose(lens.camera_matrix, camera.camera_matrix, rtol=0.01, atol=3.0)
    assert max(lens.sigma_px) < lc.MAX_SIGMA * SIZE[0]


def test_the_cli_refuses_three_copies_of_one_image_in_one_line(camera, board, tmp_path, capsys):
    frame = board_views(camera, board, 15)[3]
    assert board.detect(frame) is not None
    paths = []
    for k in range(3):
        paths.append(str(tmp_path / f"view{k}.png"))
        cv2.imwrite(paths[-1], frame)
    out = tmp_path / "lens.json"
    assert main(["calibrate", "--intrinsics", "--images", *paths, "--out", str(out)]) == 1
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert "only 1 distinct pose" in err and not out.exists()


def test_the_cli_reports_coverage_and_dropped_repeats(camera, board, tmp_path, capsys):
    frames = board_views(camera, board, 10)
    paths = []
    for k, frame in enumerate(frames + frames[:2]):
        paths.append(str(tmp_path / f"view{k}.png"))
        cv2.imwrite(paths[-1], frame)
    assert main(["calibrate", "--intrinsics", "--images", *paths, "--out", str(tmp_path / "lens.json")]) == 0
    captured = capsys.readouterr()
    report = json.loads(captured.out.strip().splitlines()[-1])
    assert report["duplicates_dropped"] == 2 and report["coverage"] > 0.3
    assert "2 view(s) repeated another's pose" in captured.err
