"""The paper's Section V claims, reproduced by `formation simulate` and read from its log."""

import subprocess
from pathlib import Path

import numpy as np
import pytest
from rosbags.highlevel import AnyReader

from formation_core.formation import formation_errors
from formation_core.rotation import quat_to_euler
from formation_core.scenario import load_scenario
from formation_log.reader import read_odometry

from conftest import CONFIG


@pytest.mark.parametrize('name', ['paper_cyclic', 'paper_chain'])
def test_formation_converges_below_one_centimetre_from_20_s(tmp_path, name):
    out = tmp_path / name
    run = subprocess.run(['formation', 'simulate', str(CONFIG / f'{name}.yaml'), '--out', str(out)],
                         capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr
    scenario = load_scenario(CONFIG / f'{name}.yaml')
    tracks = read_odometry(out / 'run.mcap')
    pos = np.stack([tracks[f'/{a}/odom'].positions for a in scenario.agents], axis=1)
    quat = np.stack([tracks[f'/{a}/odom'].quaternions for a in scenario.agents], axis=1)
    t = tracks['/uav1/odom'].stamps * 1e-9
    assert abs(t[-1] - 30.0) < 1e-9 and len(t) == 3001
    late = t >= 20.0
    err = formation_errors(pos, scenario.offsets).max(axis=1)
    assert err[0] > 1.0                      # it starts far from the shape
    assert err[late].max() < 0.01
    assert np.abs(pos[late, :, 2] - 1.0).max() < 0.01
    assert np.degrees(np.abs(quat_to_euler(quat)[..., :2])).max() < 18.0

    # an independent reader decodes every message the same way
    count = 0
    with AnyReader([Path(out / 'run.mcap')]) as reader:
        total = reader.message_count
        for conn, _, raw in reader.messages():
            msg = reader.deserialize(raw, conn.msgtype)
            count += 1
            if conn.topic == '/uav2/odom':
                last = msg
    assert count == total == 9 * 3001   # odom and cmd per agent; states; reference; centroid input
    assert abs(last.pose.pose.position.x - tracks['/uav2/odom'].positions[-1, 0]) < 1e-15
