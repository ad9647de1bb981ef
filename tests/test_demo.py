import json

from shapeball_env.cli import main


def test_demo_writes_a_result_an_image_and_a_video(tmp_path, capsys):
    assert main(["demo", "--seconds", "2", "--out", str(tmp_path)]) == 0
    result = json.loads((tmp_path / "result.json").read_text())
    assert result["policy"] == "apf" and result["steps"] == 52
    assert result["final_distance_px"] < 8.4, "the APF must have moved the ball toward the goal from (2, 8)"
    assert (tmp_path / "demo.png").stat().st_size > 10_000
    assert (tmp_path / "demo.mp4").stat().st_size > 1_000
    line = capsys.readouterr().out.strip().splitlines()[-1]
    assert line.startswith("ShapeBall-v2 with apf (seed 0):") and "final distance" in line
