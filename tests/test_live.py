"""The live view over a real flight: a client speaking the Foxglove WebSocket protocol
(foxglove.sdk.v1) lists the channels, subscribes, and what it receives matches the MCAP of
the same run."""

from __future__ import annotations

import asyncio
import json
import os
import signal
import struct
import subprocess

from ros_helpers import fresh_domain, short_scenario, terminate, wait_for_run_start

from formation_log.reader import read_states

PROTOCOL = 'foxglove.sdk.v1'
MESSAGE_DATA = 0x01
"""binary opcode of a message: u8 opcode, u32 subscription id, u64 log time [ns], payload"""


async def _watch(port: int, wanted: int) -> tuple[dict[str, dict], list[dict], dict[str, int]]:
    """(advertised channels by topic, metrics messages, binary messages per topic)."""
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
    conn.close()
    return channels, metrics, counts


def test_the_live_view_serves_the_flight_and_matches_its_log(tmp_path):
    port = 18765 + os.getpid() % 1000
    run_dir = tmp_path / 'fly'
    orchestrator = subprocess.Popen(
        ['formation', 'fly', str(short_scenario(tmp_path, 600.0)), '--out', str(run_dir), '--rate', '1.0',
         '--domain', str(fresh_domain()), '--no-analysis', '--live', '--port', str(port)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        wait_for_run_start(run_dir)
        channels, metrics, counts = asyncio.run(_watch(port, wanted=15))
    finally:
        os.killpg(orchestrator.pid, signal.SIGINT)
        try:
            out, err = orchestrator.communicate(timeout=60)
        finally:
            terminate(orchestrator)
    assert orchestrator.returncode == 130, err
    assert {'/live/scene', '/live/tf', '/live/metrics'} <= set(channels)
    assert channels['/live/scene']['schemaName'] == 'foxglove.SceneUpdate'
    assert channels['/live/tf']['schemaName'] == 'foxglove.FrameTransforms'
    assert channels['/live/metrics']['encoding'] == 'json'
    assert counts.get('/live/scene', 0) >= 5 and counts.get('/live/tf', 0) >= 5
    # one message per display period (10 Hz of simulation time): every tenth tick
    stamps = [m['stamp_ns'] for m in metrics]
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
