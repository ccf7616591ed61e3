"""The paper's Section V claims, reproduced by `formation simulate` and read from its log."""

import subprocess
from pathlib import Path

import numpy as np
import pytest
from conftest import CONFIG
from rosbags.highlevel import AnyReader

from formation_core.formation import formation_errors
from formation_core.rotation import quat_to_euler
from formation_core.scenario import load_scenario
from formation_log.reader import read_states


@pytest.mark.flight
@pytest.mark.parametrize('name', ['paper_cyclic', 'paper_chain'])
def test_formation_converges_below_one_centimetre_from_20_s(tmp_path, name):
    out = tmp_path / name
    run = subprocess.run(['formation', 'simulate', str(CONFIG / f'{name}.yaml'), '--out', str(out)],
                         capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr
    scenario = load_scenario(CONFIG / f'{name}.yaml')
    truth = read_states(out / 'run.mcap')
    assert truth.agents == scenario.agents
    pos, quat = truth.states[..., 0:3], truth.states[..., 6:10]
    t = truth.stamps * 1e-9
    assert abs(t[-1] - 30.0) < 1e-9 and len(t) == 3001
    late = t >= 20.0
    err = formation_errors(pos, scenario.offsets).max(axis=1)
    assert err[0] > 1.0                      # it starts far from the shape
    assert err[late].max() < 0.01
    assert np.abs(pos[late, :, 2] - 1.0).max() < 0.01
    assert np.degrees(np.abs(quat_to_euler(quat)[..., :2])).max() < 18.0

    # an independent reader decodes every message, every tick of every stream is there,
    # and the ground truth it decodes is the fast reader's
    count = 0
    per_topic: dict[str, int] = {}
    with AnyReader([Path(out / 'run.mcap')]) as reader:
        total = reader.message_count
        for conn, _, raw in reader.messages():
            msg = reader.deserialize(raw, conn.msgtype)
            count += 1
            per_topic[conn.topic] = per_topic.get(conn.topic, 0) + 1
            if conn.topic == '/formation/states':
                last = msg
    assert count == total
    for agent in scenario.agents:
        for stream in ('odom', 'cmd', 'consensus'):
            assert per_topic[f'/{agent}/{stream}'] == 3001, (agent, stream)
    assert per_topic['/formation/states'] == 3001
    assert abs(last.position[3] - pos[-1, 1, 0]) < 1e-15
