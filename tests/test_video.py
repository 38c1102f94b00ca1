"""``mjx_gait.video``: a few frames to GIF and MP4 that decode, and the no-GL message."""

import os
import subprocess
import sys

import numpy as np
import pytest

import mjx_gait as mg
from mjx_gait import cli, video

SHORT = dict(duration_s=0.2, fps=25, width=64, height=48)  # 11 steps -> 6 frames


@pytest.fixture(scope="module")
def short_frames():
    try:
        return video.frames(mg.PRESETS["mjx-sa0"], **SHORT)
    except video.RenderUnavailable as exc:
        pytest.skip(f"no offscreen rendering here: {exc}")


def test_frames_follow_the_reference_walk(short_frames):
    images, rate, outcome = short_frames
    assert rate == 25.0 and len(images) == 6  # steps 0, 2, ..., 10
    assert all(f.shape == (48, 64, 3) and f.dtype == np.uint8 for f in images)
    assert int(outcome.n_s) == 10 and np.ptp(np.stack(images)) > 0  # not a blank picture
    ref = mg.simulate_reference(mg.PRESETS["mjx-sa0"], n_output_steps=10)
    assert float(outcome.y_d) == float(ref.y_d)  # rendering does not touch the walk


@pytest.mark.filterwarnings("ignore:os.fork:RuntimeWarning")
def test_gif_and_mp4_decode(short_frames, tmp_path):
    from PIL import Image

    images, rate, _ = short_frames
    gif = video.write_video(str(tmp_path / "w.gif"), images, rate)
    with Image.open(gif) as im:
        assert im.n_frames == len(images) and im.size == (64, 48)
    pytest.importorskip("imageio_ffmpeg")
    import imageio.v2 as imageio

    mp4 = video.write_video(str(tmp_path / "w.mp4"), images, rate)
    with imageio.get_reader(mp4) as r:
        got = [f for f in r]
        assert r.get_meta_data()["fps"] == pytest.approx(rate)
    assert len(got) == len(images) and got[0].shape == (48, 64, 3)
    assert sorted(os.listdir(tmp_path)) == ["w.gif", "w.mp4"]  # no temporary files left
    with pytest.raises(ValueError, match=".mp4 or .gif"):
        video.write_video(str(tmp_path / "w.avi"), images, rate)


def test_no_gl_is_one_line_and_exit_3(tmp_path):
    env = dict(os.environ, MUJOCO_GL="osmesa")
    out = tmp_path / "w.gif"
    proc = subprocess.run(
        [sys.executable, "-m", "mjx_gait.video", "--design", "mjx-sa0", "--out", str(out),
         "--duration", "0.1", "--width", "32", "--height", "24"],
        capture_output=True, text=True, env=env, timeout=300,
    )  # fmt: skip
    if proc.returncode == 0:
        pytest.skip("this machine has libOSMesa: MUJOCO_GL=osmesa renders")
    assert proc.returncode == video.EXIT_NO_RENDER, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("python -m mjx_gait.video: cannot render:")
    assert "osmesa" in lines[0].lower() and not out.exists()


def test_render_cli_skips_in_one_line(capsys, monkeypatch, tmp_path):
    def unavailable(*a, **k):
        raise video.RenderUnavailable("no OpenGL for offscreen rendering: test")

    monkeypatch.setattr(video, "make_renderer", unavailable)
    ok = cli.report_video(mg.PRESETS["mjx-sa0"], str(tmp_path / "w.mp4"), "prog", **SHORT)
    err = capsys.readouterr().err.strip().splitlines()
    assert ok is False and err == ["prog: video skipped: no OpenGL for offscreen rendering: test"]
