"""`python -m mining_env.demo` (what `make demo` runs) writes a PNG and a GIF of a random episode."""

import imageio.v3 as iio
import numpy as np

from mining_env import parallel_env
from mining_env.demo import main


def test_demo_writes_the_last_frame_and_the_episode(tmp_path, capsys):
    main(["--out", str(tmp_path / "demo"), "--max-steps", "3", "--seed", "2"])
    printed = capsys.readouterr().out
    assert "random team on c3: team fitness (phi_0, phi_1) = (" in printed and "ores refined 0 (0 %)" in printed
    png = iio.imread(tmp_path / "demo" / "last_frame.png")
    gif = iio.imread(tmp_path / "demo" / "episode.gif", index=None)
    assert png.dtype == np.uint8 and png.shape[2] == 3
    assert gif.shape[0] == 4 and gif.shape[1:3] == png.shape[:2]  # the reset frame and 3 steps
    assert sorted(p.name for p in (tmp_path / "demo").iterdir()) == ["episode.gif", "last_frame.png"]

    env = parallel_env("c3", render_mode="rgb_array", max_steps=3)  # the PNG is the episode's last frame
    env.reset(seed=2)
    env.action_space("rover_0").seed(2)
    while env.agents:
        env.step({a: env.action_space(a).sample() for a in env.agents})
    assert np.array_equal(png, env.render())
