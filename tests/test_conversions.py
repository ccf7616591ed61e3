"""The raw CDR paths of formation_ros.conversions against rclpy's own serialisation: what a
node publishes as patched template bytes is the message the message-building functions
describe, and what it parses back is what was sent."""

import numpy as np
import pytest
from geometry_msgs.msg import PoseStamped
from rclpy.serialization import deserialize_message

from formation_core.controller import Sample
from formation_core.leader import CentroidOutput
from formation_core.paper_law import PAPER_SHARES
from formation_core.timing import LEADER_LAG
from formation_interfaces.msg import CentroidInput, ConsensusState
from formation_ros import conversions as C

PERIOD = 10_000_000
RNG = np.random.default_rng(7)


def _centroid(saturated: bool) -> CentroidOutput:
    u, w, ref, rate = (RNG.normal(size=2) for _ in range(4))
    return CentroidOutput(12, u, w, ref, rate, saturated, RNG.normal(size=(5, 3)), 3)


@pytest.mark.parametrize('mode', sorted(C.TRACKING_MODE_CODES))
def test_the_leader_nodes_bytes_are_its_message(mode):
    encoder = C.CentroidEncoder(mode)
    for tick, saturated in ((0, False), (7, True), (123456, False)):
        out, ns = _centroid(saturated), tick * PERIOD
        sent = encoder.encode(out, ns)
        assert deserialize_message(sent, CentroidInput) == C.centroid_message(mode, out, ns)
        stamped, applied = C.parse_centroid(sent, PERIOD)
        assert stamped == tick and applied.tick == tick + LEADER_LAG
        for got, want in ((applied.u_cm, out.u_cm), (applied.w_reference, out.w_reference),
                          (applied.w_reference_rate, out.w_reference_rate)):
            assert np.array_equal(got, want)


def test_the_reference_bytes_are_its_pose():
    encoder = C.ReferenceEncoder()
    for tick in (0, 3, 99999):
        position = RNG.normal(size=3)
        sent = encoder.encode(position, tick * PERIOD)
        assert deserialize_message(sent, PoseStamped) == C.reference_pose(position, tick * PERIOD)


def test_samples_and_commands_round_trip_through_their_bytes():
    sample = Sample(41, (1.5, -2.0), (0.25, 0.5), 0.3, -0.1, (2.0, 3.0), (0.01, -0.02), False)
    sent = C.ConsensusEncoder().encode(sample, 41 * PERIOD)
    assert C.parse_consensus(sent, PERIOD) == sample
    # the nodes' codec, straight between the bytes and the edge book's Held: the same message
    codec = C.SampleCodec(PAPER_SHARES)
    assert C.parse_consensus(codec.encode(sample.held(), 41 * PERIOD), PERIOD) == sample
    held = codec.parse(sent, PERIOD)
    assert (held.tick, held.position, held.flying) == (41, sample.position, False)
    assert np.array_equal(held.values, sample.held().values)
    stamp = deserialize_message(sent, ConsensusState).header.stamp
    assert (stamp.sec, stamp.nanosec) == (0, 410_000_000)  # tick 41 of 10 ms
    torque = RNG.normal(size=3) * 1e-3
    ns, thrust, back = C.parse_wrench(C.WrenchEncoder('uav2').encode(0.31, torque, 5 * PERIOD))
    assert (ns, thrust) == (5 * PERIOD, 0.31) and np.array_equal(back, torque)
