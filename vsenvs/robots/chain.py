"""A serial arm's kinematics on arrays: site poses and body Jacobians of N configurations at once.

The batched environments (docs/vector.md) servo N arms without N MuJoCo updates per Newton
step. :class:`KinematicChain` reads the chain from the MuJoCo model the single environment
simulates (the fixed pose of each joint's body in its parent, the hinge about that body's z
axis), so there is one description of the arm; MuJoCo's own update evaluates it one
configuration at a time, this evaluates it on a leading batch axis (the same poses to rounding,
tests/test_arm.py):

    T^world_{link_i}(q) = T^world_{link_{i-1}} O_i Rz(q_i),    T^world_site = T^world_{link_n} S,

with ``O_i`` the body's offset and ``S`` the site's pose in the last link (per copy: a camera
mount differs between copies). The body Jacobian of the site has the columns
``R^T [z_i x (p - o_i); z_i]`` (``z_i``, ``o_i``: joint i's axis and origin in the world,
``R``, ``p``: the site's orientation and position).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import mujoco
import numpy as np

from controllers.geometry import pose
from vsenvs.sim import Simulation, pose_of

__all__ = ["KinematicChain"]


@dataclass(frozen=True)
class KinematicChain:
    """The hinge chain of a serial arm (module docstring).

    Attributes:
        base: ``T^world_parent`` (4, 4) of the first joint's body's parent (fixed).
        offsets: ``O_i`` (n, 4, 4): each joint's body in its parent's frame, at ``q_i = 0``.
        link: the last joint's body (the model's index), which carries the sites.
    """

    base: np.ndarray
    offsets: np.ndarray
    link: int

    @classmethod
    def of(cls, sim: Simulation, joints: Sequence[str]) -> KinematicChain:
        """The chain of the hinges ``joints`` (base to tip) of ``sim``'s model: each joint's
        body the child of the previous one's, the hinge at the body's origin about its z axis
        (ValueError otherwise: this chain would not be MuJoCo's)."""
        model = sim.model
        ids = [sim.name_id(mujoco.mjtObj.mjOBJ_JOINT, name) for name in joints]
        bodies = [int(model.jnt_bodyid[j]) for j in ids]
        parents = [int(model.body_parentid[bodies[0]]), *bodies[:-1]]
        for j, body, parent in zip(ids, bodies, parents, strict=True):
            if (
                model.jnt_type[j] != mujoco.mjtJoint.mjJNT_HINGE
                or int(model.body_parentid[body]) != parent
                or model.body_jntnum[body] != 1
                or np.any(model.jnt_pos[j] != 0.0)
                or np.any(model.jnt_axis[j] != (0.0, 0.0, 1.0))
            ):
                raise ValueError(
                    f"joint {mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, j)!r} is not a "
                    "hinge about its body's z axis, at its origin, the child of the previous joint"
                )
        parent = int(model.body_parentid[bodies[0]])
        if model.body_jntnum[parent] or model.body_mocapid[parent] >= 0:
            raise ValueError("the chain's base must be fixed in the world")
        offsets = np.stack([_offset(model, body) for body in bodies])
        base = pose(sim.data.xmat[parent].reshape(3, 3), sim.data.xpos[parent])
        return cls(base, offsets, bodies[-1])

    @property
    def n_joints(self) -> int:
        return len(self.offsets)

    def links(self, q: np.ndarray) -> np.ndarray:
        """``T^world_{link_i}`` (N, n, 4, 4) of the configurations ``q`` (N, n) (rad)."""
        c, s = np.cos(q)[..., None], np.sin(q)[..., None]
        O = self.offsets  # O_i Rz(q_i) of every joint at once: only the first two columns mix
        M = np.broadcast_to(O, (*q.shape, 4, 4)).copy()
        M[..., 0] = c * O[..., 0] + s * O[..., 1]
        M[..., 1] = c * O[..., 1] - s * O[..., 0]
        frames = np.empty_like(M)
        T = self.base
        for i in range(q.shape[1]):
            T = frames[:, i] = T @ M[:, i]
        return frames

    def site(self, q: np.ndarray, T_link_site: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(T^world_site (N, 4, 4), body Jacobian (N, 6, n))`` of the site at ``T_link_site``
        ((4, 4), or (N, 4, 4): one per copy) in the last link, for the joints ``q`` (N, n)."""
        links = self.links(q)
        T = links[:, -1] @ T_link_site
        z, o = links[:, :, :3, 2], links[:, :, :3, 3]  # (N, n, 3): joint axes and origins
        d = T[:, None, :3, 3] - o
        linear = np.stack(
            [
                z[..., 1] * d[..., 2] - z[..., 2] * d[..., 1],
                z[..., 2] * d[..., 0] - z[..., 0] * d[..., 2],
                z[..., 0] * d[..., 1] - z[..., 1] * d[..., 0],
            ],
            axis=1,
        )  # (N, 3, n): z_i x (p - o_i)
        R_T = np.swapaxes(T[:, :3, :3], -1, -2)
        J = np.concatenate([R_T @ linear, R_T @ np.swapaxes(z, 1, 2)], axis=1)
        return T, J

    def tip(self, sim: Simulation, site: str) -> np.ndarray:
        """``S = T^{link_n}_site`` of ``site`` as ``sim``'s model has it now: the site's pose
        in its body, and the fixed bodies (a camera mount) between that body and the last link."""
        model = sim.model
        i = sim.name_id(mujoco.mjtObj.mjOBJ_SITE, site)
        T, body = pose_of(model.site_pos[i], model.site_quat[i]), int(model.site_bodyid[i])
        while model.body_jntnum[body] == 0 and body > 0:
            T, body = _offset(model, body) @ T, int(model.body_parentid[body])
        if body != self.link:
            raise ValueError(f"site {site!r} is not carried by the chain's last link")
        return T


def _offset(model: mujoco.MjModel, body: int) -> np.ndarray:
    """``T^parent_body`` of ``body`` in the model."""
    return pose_of(model.body_pos[body], model.body_quat[body])
