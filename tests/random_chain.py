"""Random serial-chain URDFs for cross-checking dynamics models (a helper, not a test).

``random_chain_urdf(rng, n_joints)`` writes a chain ``base_link -> link1 -> ... -> linkN``
with random joint axes (any unit vector), random joint origins (xyz and rpy), random
masses, random positive-definite inertias at random inertial origins and rpy, a fixed joint
from the last link to a massless link ``tool``, and sometimes an extra massive link hung
off the chain on a fixed joint.  ``random_chain_from_seed(seed)`` draws the number of
joints too, for hypothesis (``@given(seed=st.integers(0, 2**31 - 1))``).
"""

from __future__ import annotations

import numpy as np


def _fmt(values) -> str:
    """Numbers written with 17 significant digits, so the URDF holds them exactly."""
    return " ".join(f"{float(x):.17g}" for x in np.atleast_1d(values))


def _unit_vector(rng: np.random.Generator) -> np.ndarray:
    while True:
        x = rng.normal(size=3)
        norm = np.linalg.norm(x)
        if norm > 1e-3:
            return x / norm


def _rotation(rng: np.random.Generator) -> np.ndarray:
    """A uniformly random rotation matrix (QR of a Gaussian matrix, signs fixed)."""
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q = q * np.sign(np.diag(r))
    if np.linalg.det(q) < 0:
        q[:, 0] = -q[:, 0]
    return q


def _origin(rng: np.random.Generator, scale: float = 0.4) -> str:
    xyz = rng.uniform(-scale, scale, 3)
    rpy = rng.uniform(-np.pi, np.pi, 3)
    return f'<origin xyz="{_fmt(xyz)}" rpy="{_fmt(rpy)}"/>'


def _inertial(rng: np.random.Generator) -> str:
    """An <inertial> of a random box: physical principal moments, turned at random."""
    mass = rng.uniform(0.2, 5.0)
    a, b, c = rng.uniform(0.05, 0.5, 3)
    principal = mass / 12.0 * np.array([b * b + c * c, a * a + c * c, a * a + b * b])
    rotation = _rotation(rng)
    inertia = rotation @ np.diag(principal) @ rotation.T
    return (
        "<inertial>"
        f"{_origin(rng, 0.3)}"
        f'<mass value="{_fmt(mass)}"/>'
        f'<inertia ixx="{_fmt(inertia[0, 0])}" ixy="{_fmt(inertia[0, 1])}" '
        f'ixz="{_fmt(inertia[0, 2])}" iyy="{_fmt(inertia[1, 1])}" '
        f'iyz="{_fmt(inertia[1, 2])}" izz="{_fmt(inertia[2, 2])}"/>'
        "</inertial>"
    )


def random_chain_urdf(
    rng: np.random.Generator,
    n_joints: int,
    prismatic_probability: float = 0.2,
    continuous_probability: float = 0.2,
) -> str:
    """Write a random serial chain as a URDF string.

    Parameters
    ----------
    rng : numpy.random.Generator
    n_joints : int
        Number of moving joints (>= 0); each is prismatic, continuous or revolute.
    prismatic_probability, continuous_probability : float
        Chance of each joint type; revolute otherwise.

    Returns
    -------
    str
        URDF text; root link ``base_link``, moving joints ``joint1..jointN`` carrying links
        ``link1..linkN``, a fixed joint ``tool_joint`` to the massless link ``tool``, and
        possibly a fixed joint ``side_joint`` to a massive link ``side``.
    """
    parts = ['<?xml version="1.0"?>', '<robot name="random_chain">', '<link name="base_link"/>']
    for k in range(1, n_joints + 1):
        draw = rng.uniform()
        if draw < prismatic_probability:
            kind = "prismatic"
        elif draw < prismatic_probability + continuous_probability:
            kind = "continuous"
        else:
            kind = "revolute"
        # Now and then leave out <origin> or <axis> to exercise the URDF defaults.
        origin = _origin(rng) if rng.uniform() > 0.1 else ""
        axis = f'<axis xyz="{_fmt(_unit_vector(rng))}"/>' if rng.uniform() > 0.1 else ""
        if kind == "prismatic":
            limit = '<limit lower="-1" upper="1" effort="100" velocity="1"/>'
        elif kind == "revolute":
            limit = '<limit lower="-3.2" upper="3.2" effort="100" velocity="3"/>'
        else:
            limit = ""
        parent = "base_link" if k == 1 else f"link{k - 1}"
        parts.append(
            f'<joint name="joint{k}" type="{kind}"><parent link="{parent}"/>'
            f'<child link="link{k}"/>{origin}{axis}{limit}</joint>'
        )
        parts.append(f'<link name="link{k}">{_inertial(rng)}</link>')
    last = "base_link" if n_joints == 0 else f"link{n_joints}"
    parts.append(
        f'<joint name="tool_joint" type="fixed"><parent link="{last}"/>'
        f'<child link="tool"/>{_origin(rng)}</joint>'
    )
    parts.append('<link name="tool"/>')
    if n_joints > 0 and rng.uniform() < 0.5:
        host = f"link{rng.integers(1, n_joints + 1)}"
        parts.append(
            f'<joint name="side_joint" type="fixed"><parent link="{host}"/>'
            f'<child link="side"/>{_origin(rng)}</joint>'
        )
        parts.append(f'<link name="side">{_inertial(rng)}</link>')
    parts.append("</robot>")
    return "\n".join(parts)


def random_chain_from_seed(seed: int, max_joints: int = 6) -> tuple[str, int]:
    """A random chain of 1..``max_joints`` joints from an integer seed.

    Returns
    -------
    (str, int)
        The URDF text and its number of moving joints.
    """
    rng = np.random.default_rng(seed)
    n_joints = int(rng.integers(1, max_joints + 1))
    return random_chain_urdf(rng, n_joints), n_joints
