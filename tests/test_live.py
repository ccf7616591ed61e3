"""The live view over a real flight: a client speaking the Foxglove WebSocket protocol
(foxglove.sdk.v1) lists the channels, subscribes, and what it receives matches the MCAP of
the same run."""

from __future__ import annotations

import asyncio
import json
import os
import struct
import subprocess

import pytest
from conftest import CONFIG
from ros_helpers import flying, fresh_domain, ros_env, short_scenario, terminate, wait_for

from formation_core.scenario import load_scenario
from formation_log.reader import read_states
from formation_ros import params as P

PROTOCOL = 'foxglove.sdk.v1'
MESSAGE_DATA = 0x01
"""binary opcode of a message: u8 opcode, u32 subscription id, u64 log time [ns], payload"""


async def _watch(port: int, wanted: int, payloads: dict[str, list] | None = None
                 ) -> tuple[dict[str, dict], list[dict], dict[str, int]]:
    """(advertised channels by topic, metrics messages, binary messages per topic); the JSON
    messages of the topics named in ``payloads`` go into its lists."""
    from tornado.httpclient import HTTPRequest
    from tornado.websocket import websocket_connect
    request = HTTPRequest(f'ws://127.0.0.1:{port}/', headers={'Sec-WebSocket-Protocol': PROTOCOL})
    conn = None
    for _ in range(100):  # the live node starts its server with the flight: bounded retries
        try:
            conn = await websocket_connect(request, subprotocols=[PROTOCOL])
            break
        except (ConnectionError, OSError):
            await asyncio.sleep(0.1)
    assert conn is not None, f'no live view on port {port}'
    channels: dict[str, dict] = {}
    by_subscription: dict[int, str] = {}
    metrics: list[dict] = []
    counts: dict[str, int] = {}
    while len(metrics) < wanted:
        message = await asyncio.wait_for(conn.read_message(), 30)
        assert message is not None, 'the live view closed the connection'
        if isinstance(message, str):
            data = json.loads(message)
            if data['op'] == 'advertise':
                subscriptions = []
                for channel in data['channels']:
                    channels[channel['topic']] = channel
                    by_subscription[len(by_subscription) + 1] = channel['topic']
                    subscriptions.append({'id': len(by_subscription), 'channelId': channel['id']})
                await conn.write_message(json.dumps({'op': 'subscribe', 'subscriptions': subscriptions}))
            continue
        opcode, subscription, log_time = struct.unpack_from('<BIQ', message)
        assert opcode == MESSAGE_DATA
        topic = by_subscription[subscription]
        counts[topic] = counts.get(topic, 0) + 1
        if topic == '/live/metrics':
            payload = json.loads(message[13:])
            assert payload['stamp_ns'] == log_time
            metrics.append(payload)
        elif payloads is not None and topic in payloads:
            payloads[topic].append((log_time, json.loads(message[13:])))
    conn.close()
    return channels, metrics, counts


def _live_flight(tmp_path, port: int, name: str = 'paper_cyclic', payloads: dict[str, list] | None = None):
    """A paced --live flight watched until 15 metrics messages came, then ended with Ctrl-C:
    (run directory, channels, metrics, counts) of :func:`_watch`."""
    run_dir = tmp_path / 'fly'
    with flying(short_scenario(tmp_path, 600.0, name), run_dir, '--rate', '1.0', '--no-analysis',
                '--live', '--port', str(port)) as flight:
        channels, metrics, counts = asyncio.run(_watch(port, wanted=15, payloads=payloads))
        _, err = flight.interrupt()
    assert flight.process.returncode == 130, err
    return run_dir, channels, metrics, counts


@pytest.mark.flight
@pytest.mark.solo
def test_the_live_view_serves_the_flight_and_matches_its_log(tmp_path):
    run_dir, channels, metrics, counts = _live_flight(tmp_path, 18765 + os.getpid() % 1000)
    assert {'/live/scene', '/live/tf', '/live/metrics'} <= set(channels)
    assert channels['/live/scene']['schemaName'] == 'foxglove.SceneUpdate'
    assert channels['/live/tf']['schemaName'] == 'foxglove.FrameTransforms'
    assert channels['/live/metrics']['encoding'] == 'json'
    assert counts.get('/live/scene', 0) >= 5 and counts.get('/live/tf', 0) >= 5
    # one message per display period (10 Hz of simulation time): every tenth tick
    stamps = [m['stamp_ns'] for m in metrics]
    assert len(stamps) >= 5, stamps  # not an empty window: the checks below see messages
    assert all(b - a == 100_000_000 for a, b in zip(stamps, stamps[1:], strict=False)), stamps
    # the positions are the log's at the same stamp
    truth = read_states(run_dir / 'run.mcap')
    assert truth is not None
    rows = {int(ns): k for k, ns in enumerate(truth.stamps)}
    for message in metrics:
        k = rows[message['stamp_ns']]
        for i, agent in enumerate(truth.agents):
            assert message['positions'][agent] == [float(v) for v in truth.states[k, i, :3]]
    assert metrics[-1]['formation_error'] < metrics[0]['formation_error']


@pytest.mark.flight
@pytest.mark.solo
def test_the_live_view_shows_a_rotorcrafts_rotor_speeds_as_its_log_has_them(tmp_path):
    """On the rotor model the view forwards every /<agent>/motors at the display rate under
    the same name, so the run's layout plots the rotor speeds live as from the MCAP."""
    payloads: dict[str, list] = {f'/{a}/motors': [] for a in ('uav1', 'uav2', 'uav3')}
    run_dir, channels, _, _ = _live_flight(tmp_path, 19765 + os.getpid() % 1000, 'paper_cyclic_crazyflie',
                                           payloads)
    from formation_log.reader import deserialize_all
    logged = deserialize_all(run_dir / 'run.mcap', list(payloads))
    for topic, received in payloads.items():
        assert channels[topic]['encoding'] == 'json'
        assert len(received) >= 5, topic
        by_stamp = {m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec: m for _, m in logged[topic]}
        stamps = [t for t, _ in received]
        assert all(b - a == 100_000_000 for a, b in zip(stamps, stamps[1:], strict=False)), stamps
        for stamp, payload in received:
            assert payload['name'] == ['rotor1', 'rotor2', 'rotor3', 'rotor4']
            assert payload['velocity'] == list(by_stamp[stamp].velocity)


@pytest.mark.flight
@pytest.mark.solo
def test_a_live_flights_simulator_waits_until_the_view_hears_its_states(tmp_path):
    """The view reads /formation/states volatile: a match after tick 0 would lose the first
    ticks. So a --live flight's ~/start is refused, naming the view, until it is matched."""
    env = ros_env(fresh_domain())
    params = tmp_path / 'params.yaml'
    params.write_text(P.params_file_text(P.scenario_params(load_scenario(CONFIG / 'paper_cyclic.yaml'),
                                                           live=True)))
    sim = subprocess.Popen(['ros2', 'run', 'formation_sim', 'sim', '--ros-args', '--params-file', str(params)],
                           env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                           start_new_session=True)
    try:
        def refusal() -> str:
            call = subprocess.run(['ros2', 'service', 'call', '/sim/start', 'std_srvs/srv/Trigger'], env=env,
                                  capture_output=True, text=True, timeout=60)
            return call.stdout if call.returncode == 0 else ''
        answer = wait_for(refusal, 60, 'an answer of /sim/start')
    finally:
        terminate(sim)
    assert 'success=False' in answer and 'not ready: ' in answer, answer
    for listener in ('/live', '/recorder', '/uav1/agent'):
        assert f'{listener} on /' in answer, answer
    assert '/live on /formation/states' in answer, answer
