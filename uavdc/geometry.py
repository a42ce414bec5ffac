"""Geometry and movement: GN layout, the discrete move of one slot, and its projection onto
the movement constraints (1) and (2) of the paper.

Velocity of slot n is v[n] = (q[n] - q[n-1]) / tau. Constraints on every realised move:

- (1) speed:        V_min <= ||v[n]|| <= V_max
- (2) acceleration: ||v[n] - v[n-1]|| / tau <= a_max   (from the second move on; the first
  move starts from the pre-defined initial velocity and is only speed-bounded, as in the paper)
- the UAV stays in the area [0, L]^2.

Projection of an infeasible choice (documented in README): the agent asks for a velocity
v_d = (Delta / tau) (cos theta, sin theta). If v_d breaks (2), it is first pulled towards v[n-1]
along the segment between them until ||v - v[n-1]|| = a_max tau (the nearest point of the
acceleration disc on that segment; it keeps the speed within bounds because both ends are
admissible and a_max tau >= V_max + V_min is enforced by the scenario). If the move would leave
the area, the penalty P_out is flagged and the UAV slides along the border instead of crossing
it: the move is clipped componentwise to the area (the closest in-area velocity); if that breaks
(1) or (2) (in a corner, say), the velocity becomes the admissible one closest to v_d on a fixed
candidate grid (1 deg x 13 speeds) that satisfies (1), (2) and keeps the UAV inside. Such a
velocity always exists under the scenario's validation (a V_min move towards the far half of
the area is always admissible).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from .config import Scenario

__all__ = ["gn_layout", "MoveResult", "Mover"]

_SLACK = 1e-9  # numerical slack on constraint checks [m/s]


def gn_layout(scenario: Scenario, rng: np.random.Generator) -> np.ndarray:
    """K GN positions, uniform in the area. Returns (K, 2) [m]."""
    return rng.uniform(0.0, scenario.area, size=(scenario.num_gns, 2))


@dataclass(frozen=True)
class MoveResult:
    """One slot's move of every copy ([S, ...]; :meth:`Mover.move` returns one copy's, no S axis)."""

    position: np.ndarray  # [S, 2] new q[n+1] [m]
    velocity: np.ndarray  # [S, 2] realised v [m/s]
    acceleration_projected: np.ndarray  # [S] bool: v_d broke (2)
    out_of_area: np.ndarray  # [S] bool: v_d would have left the area (P_out applies)


class Mover:
    """Turns (distance level, heading level) into a feasible move of one slot, for a stack of S
    UAVs at once (:meth:`move_stack`) or for one (:meth:`move`), with the same arithmetic."""

    def __init__(self, scenario: Scenario):
        self.scenario = scenario
        tau = scenario.tau
        # discrete action tables
        self.distances = np.linspace(scenario.v_min * tau, scenario.v_max * tau, scenario.distance_levels)  # [m]
        if scenario.distance_levels == 1:
            self.distances = np.array([0.5 * (scenario.v_min + scenario.v_max) * tau])
        angles = 2.0 * np.pi * np.arange(scenario.heading_levels) / scenario.heading_levels
        self.headings = np.stack([np.cos(angles), np.sin(angles)], axis=1)  # [H, 2] unit vectors
        # candidate velocities for the border projection: [Q, 2] = [360 * 13, 2] [m/s]
        cand_angles = np.deg2rad(np.arange(360.0))
        cand_speeds = np.linspace(scenario.v_min, scenario.v_max, 13)
        dirs = np.stack([np.cos(cand_angles), np.sin(cand_angles)], axis=1)
        self.candidates = (cand_speeds[:, None, None] * dirs[None]).reshape(-1, 2)
        self._cand_step = np.ascontiguousarray((self.candidates * tau).T)               # [2, Q] m per slot

    @cached_property
    def _cand_rank(self) -> np.ndarray:
        """[D*H, Q]: the candidates ranked by squared distance to each requested velocity of the
        action table (stable: ties keep the lower index, as an argmin does), so the border
        fallback takes the first admissible one in rank order instead of an argmin over all."""
        v_table = (self.distances / self.scenario.tau)[:, None, None] * self.headings[None]  # [D, H, 2]
        diff = self.candidates[None] - v_table.reshape(-1, 1, 2)                               # [D*H, Q, 2]
        return np.argsort(np.einsum("nqi,nqi->nq", diff, diff), axis=1, kind="stable").astype(np.int32)

    def requested_velocity(self, distance_level, heading_level) -> np.ndarray:
        """v_d [..., 2] m/s of the action levels (ints or [S] int arrays)."""
        return (self.distances[distance_level] / self.scenario.tau)[..., None] * self.headings[heading_level]

    def move(self, position: np.ndarray, prev_velocity: np.ndarray | None,
             distance_level: int, heading_level: int) -> MoveResult:
        """One UAV's move from ``position`` (2,) given the previous velocity (None on the first move)."""
        m = self.move_stack(np.asarray(position, dtype=np.float64)[None],
                            None if prev_velocity is None else np.asarray(prev_velocity, dtype=np.float64)[None],
                            np.array([distance_level]), np.array([heading_level]))
        return MoveResult(m.position[0], m.velocity[0], bool(m.acceleration_projected[0]), bool(m.out_of_area[0]))

    def move_stack(self, position: np.ndarray, prev_velocity: np.ndarray | None,
                   distance_levels: np.ndarray, heading_levels: np.ndarray) -> MoveResult:
        """The move of S UAVs from ``position`` [S, 2] given their previous velocities [S, 2]
        (None on the first move, which is only speed-bounded); levels [S] int. Each copy's
        numbers come from its own row alone."""
        sc = self.scenario
        tau, area = sc.tau, sc.area
        v_req = self.requested_velocity(distance_levels, heading_levels)             # [S, 2] m/s
        v = v_req.copy()
        accel = np.zeros(len(v), dtype=bool)
        if prev_velocity is not None:
            dv = v - prev_velocity                                                   # [S, 2]
            dv_norm = np.hypot(dv[:, 0], dv[:, 1])                                   # [S]
            limit = sc.a_max * tau
            accel = dv_norm > limit + _SLACK
            if accel.any():
                v[accel] = prev_velocity[accel] + dv[accel] * (limit / dv_norm[accel])[:, None]
        new_pos = position + v * tau                                                 # [S, 2]
        out = ~np.all((new_pos >= 0.0) & (new_pos <= area), axis=1)                 # [S]
        if out.any():
            # slide along the border: the componentwise clip of the move (the admissible-in-area
            # velocity closest to v), kept where it also satisfies (1) and (2); elsewhere the
            # admissible candidate velocity closest to the requested one
            idx = np.flatnonzero(out)
            v_box = (np.clip(new_pos[idx], 0.0, area) - position[idx]) / tau        # [n, 2]
            speed = np.hypot(v_box[:, 0], v_box[:, 1])
            ok = (sc.v_min - _SLACK <= speed) & (speed <= sc.v_max + _SLACK)
            if prev_velocity is not None:
                prev = prev_velocity[idx]
                ok &= np.hypot(v_box[:, 0] - prev[:, 0], v_box[:, 1] - prev[:, 1]) <= sc.a_max * tau + _SLACK
            v[idx] = v_box
            for b in idx[~ok]:
                v[b] = self._closest_admissible(position[b], None if prev_velocity is None else prev_velocity[b],
                                                int(distance_levels[b]), int(heading_levels[b]))
            new_pos[idx] = np.clip(position[idx] + v[idx] * tau, 0.0, area)
        return MoveResult(new_pos, v, accel, out)

    def _closest_admissible(self, position: np.ndarray, prev_velocity: np.ndarray | None,
                            distance_level: int, heading_level: int) -> np.ndarray:
        """The candidate velocity [2] closest to the requested one whose next position stays in
        the area (with slack) and, from the second move on, within the acceleration bound of
        the previous velocity: the first such in the requested velocity's rank order."""
        sc = self.scenario
        nx = position[0] + self._cand_step[0]                                       # [Q] m
        ny = position[1] + self._cand_step[1]
        lo, hi = -_SLACK, sc.area + _SLACK
        feasible = (nx >= lo) & (nx <= hi) & (ny >= lo) & (ny <= hi)                 # [Q]
        if prev_velocity is not None:
            dv = (self.candidates - prev_velocity)[None]                             # [1, Q, 2]
            feasible &= np.einsum("nqi,nqi->nq", dv, dv)[0] <= (sc.a_max * sc.tau + _SLACK) ** 2
        rank = self._cand_rank[distance_level * sc.heading_levels + heading_level]   # [Q]
        first = int(np.argmax(feasible[rank]))           # the first admissible in rank order
        if not feasible[rank[first]]:  # unreachable under Scenario validation; fail loudly rather than break (1)/(2)
            raise RuntimeError(f"no admissible velocity from position {position} with v[n-1]={prev_velocity}")
        return self.candidates[rank[first]].copy()
