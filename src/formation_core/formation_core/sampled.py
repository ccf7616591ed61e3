"""The closed loop as the control rate samples it: can these gains be flown at this rate?

The laws are designed in continuous time; the nodes apply each command over one control
period T (zero-order hold). Near hover every horizontal axis of agent i is the chain
``e⁽⁴⁾ = v`` (``e = p − d_i``, ``ë = g β``, ``e⁽³⁾ = g β̇``, :mod:`formation_core.control`)
with ``v = −Σ_j a_ij (w_i − w_j) − 3λ e⁽³⁾ − 3λ² ë − λ³ ė`` and
``w = (d/dt + λ)³ e``. Sampled, the chain is ``x_{k+1} = A x_k + B v_k`` (A, B: the chain's
exact ZOH discretisation), and in the Laplacian's eigen-coordinates each eigenvalue μ
gives one 4 × 4 loop ``A + B K(μ)``. Altitude (20) and yaw (57) are sampled the same way.

On the rotor model (``vehicle.model: rotors``) the rotors' first-order lag τ_m sits between
each loop's command and the chain it drives (near hover a rotor's thrust follows its command
with the time constant of its speed): the chain gains one state, ``e⁽⁴⁾ = a``,
``ȧ = (v − a) / τ_m``, discretised exactly with it (:func:`lagged_chain`).

Model choices (docs/timing.md): a neighbour's sample is one period old but predicted to
the present with its rate, exact in this model, so the coupling is taken as current; the
centroid term (77) is bounded by its saturation and left out; torque limits and the
small-angle model are not in the loop, which is why :func:`sampled_loop` also runs the
sampled linear loop from the scenario's initial states and reports the tilt and torque it
asks for: far beyond ``max_tilt`` or the torque limit, the real vehicle does not follow
the linear loop (λ = 50 at 100 Hz is stable here, but from the paper's initial states it
asks for 183° of tilt and 42 times the torque limit, and every vehicle crashes in 0.06 s).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy import sparse
from scipy.linalg import expm

from formation_core.conventions import GRAVITY
from formation_core.rotors import mix

AGREEMENT = 1e-9
"""|z − 1| below which an eigenvalue is the agreement mode (a common offset is free)"""
GERSHGORIN_SAMPLES = 24
"""points per Gershgorin circle standing in for an uncomputed spectrum"""
TRANSIENT_LIMIT = 3000
"""most ticks of the initial transient simulated for the peak tilt and torque"""


def _zoh_chain(order: int, period: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact ZOH discretisation of an ``order``-integrator chain: (A, B)."""
    a = np.zeros((order, order))
    b = np.zeros(order)
    for row in range(order):
        for col in range(row, order):
            a[row, col] = period ** (col - row) / math.factorial(col - row)
        b[row] = period ** (order - row) / math.factorial(order - row)
    return a, b


def lagged_chain(order: int, period: float, lag: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact ZOH discretisation of an ``order``-integrator chain whose input passes a
    first-order lag of time constant ``lag`` [s] (one more state: the lagged input); without
    a lag, :func:`_zoh_chain`."""
    if lag <= 0.0:
        return _zoh_chain(order, period)
    n = order + 1
    continuous = np.zeros((n + 1, n + 1))
    for row in range(order):
        continuous[row, row + 1] = 1.0
    continuous[order, order] = -1.0 / lag
    continuous[order, n] = 1.0 / lag
    discrete = expm(continuous * period)
    return discrete[:n, :n], discrete[:n, n]


def _padded(gain: np.ndarray, size: int) -> np.ndarray:
    """A gain on the chain's states, zero on the lagged input (if the chain has one)."""
    return np.concatenate([gain, np.zeros(size - len(gain), dtype=gain.dtype)])


def chain_gain(lam: float, mu: complex) -> np.ndarray:
    """K(μ) on ``(e, ė, ë, e⁽³⁾)``: ``v = K x`` for one Laplacian eigenvalue μ."""
    return -np.array([mu * lam ** 3, lam ** 3 + 3 * mu * lam ** 2, 3 * lam ** 2 + 3 * mu * lam,
                      3 * lam + mu], dtype=complex)


def _radius(a: np.ndarray, b: np.ndarray, k: np.ndarray, free_modes: int) -> float:
    """Largest |z| of ``A + B K`` once ``free_modes`` eigenvalues at 1 are set aside."""
    z = np.linalg.eigvals(a + np.outer(b, k))
    order = np.argsort(np.abs(z - 1.0))
    kept = [z[i] for n, i in enumerate(order) if not (n < free_modes and abs(z[i] - 1.0) < AGREEMENT)]
    return float(max(abs(v) for v in kept)) if kept else 0.0


def horizontal_radius(lam: float, mus: np.ndarray, period: float,
                      lag: float = 0.0) -> tuple[float, complex]:
    """(largest |z| over the Laplacian eigenvalues ``mus``, the μ where it is); ``lag`` [s]:
    the rotors' time constant (0: the rigid body)."""
    a, b = lagged_chain(4, period, lag)
    worst, where = 0.0, complex(0.0)
    for mu in mus:
        r = _radius(a, b, _padded(chain_gain(lam, complex(mu)), len(b)),
                    1 if abs(mu) < AGREEMENT else 0)
        if r > worst:
            worst, where = r, complex(mu)
    return worst, where


def altitude_radius(a1: float, a2: float, mass: float, period: float, lag: float = 0.0) -> float:
    """Largest |z| of the sampled altitude law (20): ``z̈ = −(a1 ż + a2 (z − z^d)) / m``."""
    a, b = lagged_chain(2, period, lag)
    return _radius(a, b, _padded(-np.array([a2, a1]) / mass, len(b)), 1 if a2 == 0 else 0)


def yaw_radius(damping: float, mus: np.ndarray, period: float, lag: float = 0.0) -> float:
    """Largest |z| of the sampled yaw consensus (57) over the Laplacian eigenvalues."""
    a, b = lagged_chain(2, period, lag)
    return max(_radius(a, b, _padded(-np.array([mu, mu + damping], dtype=complex), len(b)),
                       1 if abs(mu) < AGREEMENT else 0) for mu in mus)


def motor_lag(scenario) -> float:
    """[s] the rotors' time constant the loops see (0 on the rigid body)."""
    return scenario.vehicle.tau_m if scenario.vehicle.has_rotors else 0.0


def initial_rotor_cuts(scenario) -> dict[str, str]:
    """agent -> why the rotors cannot make its first command (the altitude law (20) at its
    initial state, no torque), for the agents whose first command the mixer must cut; {} on
    the rigid body."""
    vehicle = scenario.vehicle
    if not vehicle.has_rotors:
        return {}
    g = scenario.gains
    out = {}
    for agent, state in zip(scenario.agents, scenario.initial, strict=True):
        roll, pitch = state.euler[0], state.euler[1]
        thrust = ((vehicle.mass * vehicle.gravity - g.altitude_a1 * state.velocity[2]
                   - g.altitude_a2 * (state.position[2] - scenario.altitude))
                  / (math.cos(roll) * math.cos(pitch)))
        thrust = min(max(thrust, 0.0), vehicle.max_thrust)
        _, cut = mix(vehicle, np.array([thrust]), np.zeros((1, 3)))
        if cut[0]:
            most = 4.0 * vehicle.k_eta * vehicle.rotor_speed_max ** 2
            out[agent] = (f'its first thrust command {thrust:.4g} N is beyond the {most:.4g} N the rotors '
                          f'make at {vehicle.rotor_speed_max:g} rad/s' if thrust > most else
                          f'its first thrust command {thrust:.4g} N is below what the rotors make at '
                          f'{vehicle.rotor_speed_min:g} rad/s')
    return out


def gershgorin_points(in_degrees: np.ndarray) -> np.ndarray:
    """Points on the circles ``|μ − d| = d`` of the in-degrees: where a Laplacian's
    eigenvalues lie, for graphs too large to compute them."""
    degrees = np.unique(np.round(in_degrees, 12))
    phases = np.exp(2j * np.pi * np.arange(GERSHGORIN_SAMPLES) / GERSHGORIN_SAMPLES)
    return np.concatenate([[0.0]] + [d + d * phases for d in degrees if d > 0])


@dataclass(frozen=True)
class SampledLoop:
    """What :func:`sampled_loop` found; ``radius`` ≥ 1 means the sampled loop diverges."""

    horizontal: float
    """largest |z| of the horizontal consensus loop (the agreement mode set aside)"""
    worst_eigenvalue: complex
    """the Laplacian eigenvalue μ where ``horizontal`` is"""
    altitude: float
    yaw: float
    spectrum_exact: bool
    """False: μ sampled on the Gershgorin circles (the spectrum was not computed)"""
    peak_tilt: float
    """[rad] largest |roll| or |pitch| the sampled linear loop asks for from the initial states"""
    peak_torque_ratio: float
    """largest torque it asks for, as a multiple of the vehicle's limit"""
    motor_lag: float = 0.0
    """[s] the rotors' time constant in the loop (0: the rigid body)"""
    rotor_cuts: dict[str, str] = field(default_factory=dict)
    """agent -> why the rotors must cut its first command (:func:`initial_rotor_cuts`)"""

    @property
    def radius(self) -> float:
        """Spectral radius of the whole sampled loop: the largest of its horizontal, altitude and yaw
        parts."""
        return max(self.horizontal, self.altitude, self.yaw)


DENSE_LAPLACIAN = 64
"""[agents] up to which the transient's Laplacian is a dense matrix"""


def _peak_transient(scenario, period: float) -> tuple[float, float]:
    """(peak tilt [rad], peak torque / limit) of the sampled linear horizontal loop from
    the scenario's initial states, on its first graph, over the initial transient."""
    lam = scenario.gains.lam
    graph = scenario.phases.graphs[0]
    senders, receivers, weights = graph.edge_arrays()
    n = scenario.n_agents
    a, b = lagged_chain(4, period, motor_lag(scenario))
    vehicle = scenario.vehicle
    ticks = int(min(TRANSIENT_LIMIT, max(2.0, 10.0 / lam) / period, scenario.timing.duration / period + 1))
    # both axes at once, axis x in column 0, y in column 1:
    # ẍ = g θ (pitch, inertia[1]); ÿ = −g φ (roll, inertia[0])
    sign = np.array([1.0, -1.0])
    attitude = [1, 0]
    x = np.zeros((n, 2, len(b)))
    for i, state in enumerate(scenario.initial):
        x[i, :, 0] = np.asarray(state.position[:2]) - np.asarray(scenario.offsets[i][:2])
        x[i, :, 1] = state.velocity[:2]
        x[i, :, 2] = sign * GRAVITY * np.asarray(state.euler)[attitude]
        x[i, :, 3] = sign * GRAVITY * np.asarray(state.angular_velocity)[attitude]
    limit = np.asarray(vehicle.max_torque)[attitude] / np.asarray(vehicle.inertia)[attitude]
    # the graph's Laplacian (in-degree minus adjacency, receivers' rows): one product a
    # tick, dense for a few agents (less overhead), sparse for a swarm
    laplacian = (sparse.csr_array((weights, (receivers, receivers)), shape=(n, n))
                 - sparse.csr_array((weights, (receivers, senders)), shape=(n, n)))
    if n <= DENSE_LAPLACIAN:
        laplacian = laplacian.toarray()
    # w = [λ³, 3λ², 3λ, 1] · x;  v = −L w − [0, λ³, 3λ², 3λ] · x  (with a motor lag, x[..., 4]
    # is the lagged snap: the chain's input, not fed back); rows of x: (agent, axis)
    gains = np.zeros((len(b), 2))
    gains[:4, 0] = (lam ** 3, 3 * lam ** 2, 3 * lam, 1.0)
    gains[1:4, 1] = (lam ** 3, 3 * lam ** 2, 3 * lam)
    x = x.reshape(2 * n, len(b))
    step, drive = np.ascontiguousarray(a.T), b[None, :]
    tilt = np.zeros(2)
    torque = np.zeros(2)
    for tick in range(ticks):
        w_and_damping = (x @ gains).reshape(n, 2, 2)
        v = -(laplacian @ w_and_damping[:, :, 0]) - w_and_damping[:, :, 1]
        np.maximum(tilt, np.abs(x[:, 2]).reshape(n, 2).max(axis=0) / GRAVITY, out=tilt)
        np.maximum(torque, np.abs(v).max(axis=0) / GRAVITY / limit, out=torque)
        x = x @ step + v.reshape(2 * n, 1) * drive
        if tick % 64 == 0 and (not np.isfinite(x).all() or tilt.max() > 1e6):
            return math.inf, math.inf
    if not np.isfinite(x).all() or not np.isfinite(tilt).all():
        return math.inf, math.inf
    return float(tilt.max()), float(torque.max())


def sampled_loop(scenario) -> SampledLoop:
    """The sampled closed loop of a scenario (every graph of its schedule) at its control
    rate; see the module docstring for the model."""
    period = scenario.timing.control_dt
    gains = scenario.gains
    mus_all: list[np.ndarray] = []
    exact = True
    for graph in scenario.phases.graphs:
        props = graph.properties()
        if props.eigenvalues or not graph.agents:
            mus_all.append(np.array(props.eigenvalues, dtype=complex))
        else:
            exact = False
            _, receivers, weights = graph.edge_arrays()
            mus_all.append(gershgorin_points(np.bincount(receivers, weights, len(graph.agents))))
    mus = np.unique(np.round(np.concatenate(mus_all), 9)) if mus_all else np.zeros(1)
    lag = motor_lag(scenario)
    horizontal, worst = horizontal_radius(gains.lam, mus, period, lag)
    tilt, torque = _peak_transient(scenario, period)
    return SampledLoop(horizontal=horizontal, worst_eigenvalue=worst,
                       altitude=altitude_radius(gains.altitude_a1, gains.altitude_a2,
                                                scenario.vehicle.mass, period, lag),
                       yaw=yaw_radius(gains.yaw_damping, mus, period, lag), spectrum_exact=exact,
                       peak_tilt=tilt, peak_torque_ratio=torque, motor_lag=lag,
                       rotor_cuts=initial_rotor_cuts(scenario))
