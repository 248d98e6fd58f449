"""End to end: `python -m hwm_envs.demo` writes an mp4 per task and prints a summary per task."""

import subprocess
import sys

import imageio_ffmpeg
import numpy as np

import hwm_envs


def test_demo_writes_a_video_per_task(tmp_path):
    result = subprocess.run(
        [sys.executable, "-m", "hwm_envs.demo", "--out", str(tmp_path), "--steps", "4"],
        capture_output=True,
        text=True,
        timeout=300,
        check=True,
    )
    lines = [line for line in result.stdout.splitlines() if line.startswith("HWM-")]
    assert len(lines) == len(hwm_envs.ENV_IDS)
    for env_id in hwm_envs.ENV_IDS:
        video = tmp_path / f"{env_id}.mp4"
        assert video.stat().st_size > 1000
        reader = imageio_ffmpeg.read_frames(str(video))
        meta = next(reader)
        frames = [np.frombuffer(f, np.uint8) for f in reader]
        assert meta["size"] == (480, 360) and len(frames) == 5
        assert frames[-1].std() > 10  # a real picture, not a blank frame


def test_demo_rejects_bad_arguments(tmp_path):
    result = subprocess.run(
        [sys.executable, "-m", "hwm_envs.demo", "--out", str(tmp_path), "--steps", "0"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert result.returncode != 0 and "--steps must be positive" in result.stderr
