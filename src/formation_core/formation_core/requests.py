"""Mid-flight requests to the leader node, checked without ROS: a new reference, a new
shape, new gains. Each takes the request's text (YAML as under the scenario's key) and
returns what to apply, or raises :class:`RequestRefused` saying why; the node only wires
services to these and announces what they return.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any, TypeVar

import yaml

from formation_core.formation import FormationError, OffsetSchedule, ShapeChange
from formation_core.reference import BlendedReference, Reference
from formation_core.scenario import ScenarioError, parse_formation, parse_gain_change, parse_reference
from formation_core.tuning import GainChange

ANNOUNCE_LEAD = 0.5
"""[s] of simulation time between accepting a change the agents must hear of (a shape, gains)
and its start, so that every agent holds the announcement before the first tick that uses it"""
MAX_TRANSITION = 600.0
"""[s] longest transition a request may ask for"""
REPEAT_WINDOW = 10.0
"""[s] of wall-clock time within which a request equal to the one a service answered last
is that request sent again: a client re-sends when an answer is lost (rmw_fastrtps drops
the answer to a new client's first request when the server has not matched the client's
response reader yet, ros2/rmw_fastrtps#842), and longer than any client's wait (the ros2
CLI's 5 s)"""

Request = TypeVar('Request')
Response = TypeVar('Response')


class RequestRefused(ValueError):
    """A request that cannot be applied; the message says why."""


def _yaml(text: str) -> Any:
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise RequestRefused(f'request: not YAML: {exc}') from None


def transition(value: float, name: str) -> float:
    """A transition length [s] in (0, MAX_TRANSITION]."""
    if not (0.0 < value <= MAX_TRANSITION):
        raise RequestRefused(f'{name}: must be in (0, {MAX_TRANSITION:g}] s (got {value:g})')
    return float(value)


def reference_request(current: Reference, text: str, blend_duration: float, start: float,
                      now: float) -> BlendedReference:
    """The blend from ``current`` into the reference of ``text`` from ``start`` [s]; the
    altitude must stay (the agents hold their altitude set-point for the whole run)."""
    try:
        new = parse_reference(_yaml(text), 'request')
    except ScenarioError as exc:
        raise RequestRefused(str(exc)) from None
    duration = transition(blend_duration, 'blend_duration')
    altitude = current.sample(now)[0, 2]
    if abs(new.sample(now)[0, 2] - altitude) > 1e-9:
        raise RequestRefused(f'reference.altitude: must stay {altitude:g} m (the agents hold '
                             'their altitude set-point for the whole run)')
    return BlendedReference(current, new, start, duration)


def formation_request(shape: OffsetSchedule, text: str, duration: float, start: float,
                      agents: tuple[str, ...]) -> tuple[OffsetSchedule, ShapeChange]:
    """``shape`` followed by the change to the formation of ``text`` from ``start`` [s]."""
    try:
        change = ShapeChange(start, transition(duration, 'duration'),
                             parse_formation(_yaml(text), agents, 'request'))
        return shape.then(change), change
    except (ScenarioError, FormationError) as exc:
        raise RequestRefused(str(exc)) from None


def gains_request(text: str, start: float) -> GainChange:
    """The gain change of ``text`` (the gains a flight may change) from ``start`` [s]."""
    try:
        return GainChange(start, tuple(parse_gain_change(_yaml(text), 'request').items()))
    except ScenarioError as exc:
        raise RequestRefused(str(exc)) from None


def answering_repeats(serve: Callable[[Request, Response], Response], window: float = REPEAT_WINDOW,
                      clock: Callable[[], float] = time.monotonic) -> Callable[[Request, Response], Response]:
    """``serve`` (a service callback: request, empty response -> response) that answers a
    request equal (``==``) to the last one it served, within ``window`` [s] of ``clock``, with
    that request's response again instead of serving it twice: a re-sent request is one
    change, whatever its first answer said (a start computed at its arrival stays that start)."""
    last: list[tuple[Request, Response, float]] = []

    def serve_once(request: Request, response: Response) -> Response:
        now = clock()
        if last and last[0][0] == request and now - last[0][2] <= window:
            return last[0][1]
        answer = serve(request, response)
        last[:] = [(request, answer, now)]
        return answer
    return serve_once
