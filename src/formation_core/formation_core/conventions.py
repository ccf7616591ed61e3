"""The one place where frames, orders and signs are fixed.

Frames (REP-103)
    world  ENU: x east, y north, z up. Gravity is ``-GRAVITY * e_z``.
    body   FLU: x forward, y left, z up; thrust acts along +z of the body.

Attitude
    Euler angles are ZYX (yaw ψ about world z, then pitch θ about the new y, then
    roll φ about the newest x): ``R = Rz(ψ) Ry(θ) Rx(φ)`` maps body vectors to world.
    Angle vectors are ordered ``Φ = (φ, θ, ψ)`` as in the paper.

Quaternion order
    ``(x, y, z, w)`` everywhere in this code base, the order of ROS messages and of
    scipy; no conversion is ever needed at the ROS boundary.

Signs of the horizontal chain
    With the altitude law (20) holding the vertical thrust component at m g, the
    world acceleration is ``(F/m) R e_z - g e_z``. Linearised about hover at yaw ψ:

        ẍ = g (θ cos ψ + φ sin ψ),   ÿ = g (θ sin ψ - φ cos ψ)

    i.e. ``a_h = g R2(ψ) α`` with the *tilt vector* ``α = (θ, -φ)``. At ψ = 0 this is
    ``ẍ = +g θ`` and ``ÿ = -g φ`` (errata 3): pitching nose-down (θ > 0 in FLU) drives
    the vehicle forward, rolling right (φ > 0) drives it towards -y. The constants below
    are these two signs; :mod:`formation_core.control` uses nothing else, and a test
    checks them against the nonlinear dynamics.
"""

from __future__ import annotations

GRAVITY: float = 9.81
"""Standard gravity used by default [m/s²]."""

PITCH_TO_X_SIGN: float = +1.0
"""Sign of ∂ẍ/∂θ at hover, ψ = 0 (tilt vector component α_x = +θ)."""

ROLL_TO_Y_SIGN: float = -1.0
"""Sign of ∂ÿ/∂φ at hover, ψ = 0 (tilt vector component α_y = -φ)."""

GROUND_ALTITUDE: float = 0.0
"""Altitude of the ground plane [m]: the vehicles start on it, land on it and cannot pass it
(:func:`formation_core.dynamics.ground_contact`)."""

QUATERNION_ORDER: str = 'xyzw'
WORLD_FRAME: str = 'world'


def body_frame(agent: str) -> str:
    """TF frame id of an agent's body: ``<agent>/base_link``."""
    return f'{agent}/base_link'
