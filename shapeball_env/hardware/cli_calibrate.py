"""``shapeball calibrate``: compute and save the homography and the colour ranges, or the lens model.

``--intrinsics``: the camera matrix and distortion (OpenCV model) from views of a ``--board``
(``checkerboard:COLSxROWS:SQUARE_MM`` or ``charuco:COLSxROWS:SQUARE_MM:MARKER_MM``) held at
varied tilts and positions, the image corners included: ``--images`` (stills) or a live
``--camera`` (a view every ``--interval-s`` in which the board is found, until ``--views``). Writes
camera.camera_matrix, dist_coeffs and lens_image_size into the config; then calibrate the
homography again (without ``--intrinsics``): it maps undistorted points.

Otherwise:
From a live camera (``--camera SOURCE``: index, device, file or stream URL; the newest frame after
``--settle-s``) or a still image (``--image PATH``). Reference points: the four corner ArUco
markers (see ``hardware.calibration``) or ``--points "u,v=x,y;..."`` (image pixel = surface pixel,
at least 4). Colours: one ball of each ``--colours`` name must be visible. Writes the config (merged
into ``--base`` if given) to ``--out`` and a check image (surface grid drawn back, reference points,
ball positions) to ``--check-image`` (default: next to ``--out``).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from . import needs_hardware_extra

LENS_HINT_RMS_PX = 0.03
"""A marker fit worse than this (surface pixels RMS) without a lens model suggests calibrating the lens."""


def add_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "calibrate",
        help="compute the camera homography and ball colour ranges",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--camera", help="camera index, device path, video file or stream URL")
    src.add_argument("--image", help="a still image of the display")
    src.add_argument("--images", nargs="+", help="--intrinsics: still images of the board")
    p.add_argument("--out", required=True, help="hardware config JSON to write")
    p.add_argument("--base", help="hardware config to start from (port, camera, lens model, ...)")
    p.add_argument("--colours", default="orange", help="comma-separated ball colours visible in the image")
    p.add_argument("--points", help="manual reference points 'u,v=x,y;...' instead of the markers")
    p.add_argument("--check-image", help="where to write the check image (PNG)")
    p.add_argument("--settle-s", type=float, default=0.5, help="live camera: wait this long before grabbing")
    p.add_argument("--intrinsics", action="store_true", help="calibrate the lens (camera matrix, distortion)")
    p.add_argument("--board", default="checkerboard:9x7:25", help="--intrinsics: the board (squares, mm)")
    p.add_argument("--views", type=int, default=15, help="--intrinsics, live camera: board views to collect")
    p.add_argument("--interval-s", type=float, default=0.5, help="--intrinsics, live camera: s between views")
    p.add_argument("--timeout-s", type=float, default=120.0, help="--intrinsics, live camera: give up after")
    p.set_defaults(func=run)
    return p


def _grab(args, cam_cfg) -> np.ndarray:
    import cv2

    if args.image:
        frame = cv2.imread(args.image)
        if frame is None:
            raise ValueError(f"cannot read image {args.image}")
        return frame
    from .camera import CameraReader

    reader = CameraReader.from_config(cam_cfg, args.camera)
    try:
        time.sleep(args.settle_s)
        return reader.latest(max(cam_cfg.max_frame_age_s, 1.0))[0].copy()
    finally:
        reader.close()


def _board_views(args, board, cam_cfg) -> tuple[list, tuple[int, int] | None]:
    """(detected views, image size) from --images or the live camera."""
    import cv2

    if args.images:
        views, size = [], None
        for path in args.images:
            frame = cv2.imread(path)
            if frame is None:
                raise ValueError(f"cannot read image {path}")
            if size not in (None, frame.shape[1::-1]):
                raise ValueError(
                    f"{path} is {frame.shape[1]}x{frame.shape[0]}, the others {size[0]}x{size[1]}: "
                    "all views must come from the camera at one size"
                )
            size = frame.shape[1::-1]
            found = board.detect(frame)
            print(f"shapeball calibrate: {path}: {'board found' if found else 'no board'}", file=sys.stderr)
            if found is not None:
                views.append(found)
        return views, size
    from .camera import CameraReader

    reader = CameraReader.from_config(cam_cfg, args.camera)
    try:
        views, size, deadline = [], None, time.monotonic() + args.timeout_s
        while len(views) < args.views and time.monotonic() < deadline:
            time.sleep(args.interval_s)
            frame = reader.latest(max(cam_cfg.max_frame_age_s, 1.0))[0]
            size, found = frame.shape[1::-1], board.detect(frame)
            if found is not None:
                views.append(found)
                print(f"shapeball calibrate: view {len(views)}/{args.views}; move the board", file=sys.stderr)
        return views, size
    finally:
        reader.close()


def _run_intrinsics(args, base) -> int:
    from .hardware_config import load_hardware_config, save_hardware_config
    from .lens_calibration import Board, calibrate_lens

    try:
        if args.image:
            raise ValueError("--intrinsics needs several views of the board: --images A.png B.png ... or --camera")
        board = Board.parse(args.board)
        print(
            f"shapeball calibrate: looking for the {board.kind} ({board.cols}x{board.rows} squares of "
            f"{board.square_mm:g} mm) at varied tilts and positions",
            file=sys.stderr,
        )
        views, size = _board_views(args, board, base.camera)
        lens = calibrate_lens(views, size or (0, 0))  # no size: no frame, so no views, which it refuses
        if lens.duplicates:
            print(
                f"shapeball calibrate: {lens.duplicates} view(s) repeated another's pose and were left out",
                file=sys.stderr,
            )
    except (ValueError, RuntimeError) as e:
        print(f"shapeball calibrate: {e}", file=sys.stderr)
        return 1
    d = base.to_dict()
    if args.camera and not args.base:
        d["camera"]["source"] = args.camera
    d["camera"].update(
        camera_matrix=lens.camera_matrix.tolist(),
        dist_coeffs=lens.dist_coeffs.tolist(),
        lens_image_size=list(lens.image_size),
    )
    try:
        save_hardware_config(load_hardware_config(d), args.out)
    except OSError as e:
        print(f"shapeball calibrate: {e}", file=sys.stderr)
        return 2
    print(
        json.dumps(
            {
                "out": args.out,
                "rms_px": lens.rms_px,
                "views": lens.views,
                "duplicates_dropped": lens.duplicates,
                "coverage": round(lens.coverage, 3),
                "sigma_px": [round(v, 3) for v in lens.sigma_px],
                "image_size": list(lens.image_size),
                "camera_matrix": lens.camera_matrix.tolist(),
                "dist_coeffs": lens.dist_coeffs.tolist(),
                "next": "calibrate the homography with this config as --base (it maps undistorted points)",
            }
        )
    )
    return 0


@needs_hardware_extra
def run(args) -> int:
    import cv2

    from .calibration import calibrate_colour, calibrate_homography, check_image
    from .hardware_config import ConfigError, load_hardware_config, save_hardware_config
    from .homography import apply_homography, undistort_points

    try:
        base = load_hardware_config(args.base) if args.base else load_hardware_config({})
    except ConfigError as e:
        print(f"shapeball calibrate: {e}", file=sys.stderr)
        return 2
    if args.intrinsics:
        return _run_intrinsics(args, base)
    if args.images:
        print("shapeball calibrate: --images is for --intrinsics; give one --image of the display", file=sys.stderr)
        return 2
    dcfg = base.display_config()
    cam = base.camera
    K = None if cam.camera_matrix is None else np.array(cam.camera_matrix, float)
    D = None if cam.dist_coeffs is None else np.array(cam.dist_coeffs, float)
    names = [c.strip() for c in args.colours.split(",") if c.strip()]
    print(
        f"shapeball calibrate: looking for {'the given points' if args.points else 'corner markers 0-3 (DICT_4X4_50)'} "
        f"and one ball each of {', '.join(names)} on the flat display",
        file=sys.stderr,
    )
    try:
        frame = _grab(args, cam)
        points = None
        if args.points:
            points = [
                ([float(v) for v in a.split(",")], [float(v) for v in b.split(",")])
                for a, b in (pair.split("=") for pair in args.points.split(";"))
            ]
        H, rms, ref = calibrate_homography(frame, dcfg.rows, dcfg.cols, points, K, D)
        colours, areas, balls = {}, [], []
        for name in names:
            rng, area, uv = calibrate_colour(frame, name)
            colours[name] = rng.to_list()
            areas.append(area)
            balls.append((name, uv, apply_homography(H, undistort_points(uv[None], K, D))[0]))
    except (ValueError, RuntimeError) as e:  # no markers or balls found, a camera that cannot be opened or read
        print(f"shapeball calibrate: {e}", file=sys.stderr)
        return 1
    if K is None and rms > LENS_HINT_RMS_PX:
        print(
            f"shapeball calibrate: the markers fit the homography to {rms:.3f} pixel RMS; if the lens distorts, "
            "calibrate it first (--intrinsics) and pass that config as --base",
            file=sys.stderr,
        )
    d = base.to_dict()
    if args.camera and not args.base:
        d["camera"]["source"] = args.camera
    d["calibration"]["homography"] = H.tolist()
    if areas:
        d["calibration"]["ball_area_px"] = float(np.median(areas))
    d["colours"] = {**d["colours"], **colours}
    cfg = load_hardware_config(d)
    check = args.check_image or str(Path(args.out).with_suffix(".check.png"))
    try:
        save_hardware_config(cfg, args.out)
        if not cv2.imwrite(check, check_image(frame, H, dcfg.rows, dcfg.cols, balls, ref, K, D)):
            raise OSError(f"cannot write the check image {check}")
    except OSError as e:
        print(f"shapeball calibrate: {e}", file=sys.stderr)
        return 2
    print(
        json.dumps(
            {
                "out": args.out,
                "check_image": check,
                "reference_points": len(ref),
                "rms_px": rms,
                "balls": {n: [round(float(v), 3) for v in xy] for n, _, xy in balls},
                "ball_area_px": d["calibration"]["ball_area_px"],
            }
        )
    )
    return 0
