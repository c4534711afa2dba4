"""Offscreen rendering (MUJOCO_GL=egl) through `dragon sim --render`; behind the `render` marker and never needed
by the rest of the suite. MUJOCO_GL is read when mujoco is imported, so each case runs in a fresh process."""
import json
import os
import subprocess
import sys

import pytest

pytestmark = pytest.mark.render
ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _render(path, scene):
    env = dict(os.environ, MUJOCO_GL="egl")
    proc = subprocess.run([sys.executable, "-m", "tools.cli", "sim", "--scene", scene, "--realtime", "--speed", "50",
                           "--duration", "0.5", "--port", "0", "--control-port", "0", "--render", str(path),
                           "--render-fps", "20", "--json"], capture_output=True, text=True, cwd=ROOT, env=env,
                          timeout=120)
    if proc.returncode != 0 and "cannot create an offscreen GL context" in proc.stderr:
        pytest.skip(f"no offscreen GL context: {proc.stderr.strip().splitlines()[-1]}")
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout)


@pytest.mark.parametrize("name, scene", [("plate.png", "plate"), ("box.mp4", "box")])
def test_dragon_sim_renders_offscreen(tmp_path, name, scene):
    summary = _render(tmp_path / name, scene)
    assert summary["render"]["frames"] == 11  # 0 .. 0.5 s at 20 fps
    assert (tmp_path / name).stat().st_size > 2000
    if name.endswith(".png"):
        import numpy as np
        from PIL import Image
        img = np.asarray(Image.open(tmp_path / name))
        assert img.shape[:2] == (480, 640) and img.std() > 5  # a picture, not a blank


def test_render_rejects_unknown_file_types(tmp_path, capsys):
    from tools.cli import main
    assert main(["sim", "--render", str(tmp_path / "x.gif"), "--port", "0", "--control-port", "0",
                 "--duration", "0.1"]) == 2
    assert ".mp4 or .png" in capsys.readouterr().err
