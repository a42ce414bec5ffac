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

import numpy as np

from .config import Scenario

__all__ = ["gn_layout", "MoveResult", "Mover"]

_SLACK = 1e-9  # numerical slack on constraint checks [m/s]


def gn_layout(scenario: Scenario, rng: np.random.Generator) -> np.ndarray:
    """K GN positions, uniform in the area. Returns (K, 2) [m]."""
    return rng.uniform(0.0, scenario.area, size=(scenario.num_gns, 2))


@dataclass(frozen=True)
class MoveResult:
    position: np.ndarray  # (2,) new q[n+1] [m]
    velocity: np.ndarray  # (2,) realised v [m/s]
    requested_velocity: np.ndarray  # (2,) v_d [m/s]
    acceleration_projected: bool  # v_d broke (2)
    out_of_area: bool  # v_d would have left the area (P_out applies)


class Mover:
    """Turns (distance level, heading level) into a feasible move of one slot."""

    def __init__(self, scenario: Scenario):
        self.scenario = scenario
        tau = scenario.tau
        # discrete action tables
        self.distances = np.linspace(scenario.v_min * tau, scenario.v_max * tau, scenario.distance_levels)  # [m]
        if scenario.distance_levels == 1:
            self.distances = np.array([0.5 * (scenario.v_min + scenario.v_max) * tau])
        angles = 2.0 * np.pi * np.arange(scenario.heading_levels) / scenario.heading_levels
        self.headings = np.stack([np.cos(angles), np.sin(angles)], axis=1)  # [H, 2] unit vectors
        # candidate velocities for the border projection: [360 * 13, 2] [m/s]
        cand_angles = np.deg2rad(np.arange(360.0))
        cand_speeds = np.linspace(scenario.v_min, scenario.v_max, 13)
        dirs = np.stack([np.cos(cand_angles), np.sin(cand_angles)], axis=1)
        self._candidates = (cand_speeds[:, None, None] * dirs[None]).reshape(-1, 2)

    def requested_velocity(self, distance_level: int, heading_level: int) -> np.ndarray:
        return self.distances[distance_level] / self.scenario.tau * self.headings[heading_level]

    def move(self, position: np.ndarray, prev_velocity: np.ndarray | None,
             distance_level: int, heading_level: int) -> MoveResult:
        """One slot's move from ``position`` given the previous velocity (None on the first move)."""
        sc = self.scenario
        tau, area = sc.tau, sc.area
        v_req = self.requested_velocity(distance_level, heading_level)
        v = v_req
        accel_projected = False
        if prev_velocity is not None:
            dv = v - prev_velocity
            dv_norm = float(np.hypot(dv[0], dv[1]))
            limit = sc.a_max * tau
            if dv_norm > limit + _SLACK:
                v = prev_velocity + dv * (limit / dv_norm)
                accel_projected = True
        new_pos = position + v * tau
        out = not (0.0 <= new_pos[0] <= area and 0.0 <= new_pos[1] <= area)
        if out:
            # slide along the border: the box projection of the move (componentwise clip) is the
            # admissible-in-area velocity closest to v; keep it if it also satisfies (1) and (2)
            v = (np.clip(new_pos, 0.0, area) - position) / tau
            if not self._admissible(v, prev_velocity):
                v = self._closest_admissible(position, prev_velocity, v_req)
            new_pos = np.clip(position + v * tau, 0.0, area)
        return MoveResult(new_pos, v, v_req, accel_projected, out)

    def _admissible(self, v: np.ndarray, prev_velocity: np.ndarray | None) -> bool:
        sc = self.scenario
        speed = float(np.hypot(v[0], v[1]))
        if not sc.v_min - _SLACK <= speed <= sc.v_max + _SLACK:
            return False
        if prev_velocity is None:
            return True
        return float(np.hypot(v[0] - prev_velocity[0], v[1] - prev_velocity[1])) <= sc.a_max * sc.tau + _SLACK

    def _closest_admissible(self, position: np.ndarray, prev_velocity: np.ndarray | None,
                            v_req: np.ndarray) -> np.ndarray:
        sc = self.scenario
        cand = self._candidates  # [C, 2], speeds already within [V_min, V_max]
        nxt = position + cand * sc.tau
        ok = np.all((nxt >= -_SLACK) & (nxt <= sc.area + _SLACK), axis=1)
        if prev_velocity is not None:
            dv = cand - prev_velocity
            ok &= np.einsum("ij,ij->i", dv, dv) <= (sc.a_max * sc.tau + _SLACK) ** 2
        if not ok.any():  # unreachable under Scenario validation; fail loudly rather than break (1)/(2)
            raise RuntimeError(f"no admissible velocity from position {position} with v[n-1]={prev_velocity}")
        idx = np.flatnonzero(ok)
        diff = cand[idx] - v_req
        best = idx[np.argmin(np.einsum("ij,ij->i", diff, diff))]
        return cand[best].copy()
