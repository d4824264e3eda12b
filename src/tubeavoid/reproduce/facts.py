"""Read-only queries on one run, for the explanations and the figures' marks."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from tubeavoid.guidance import path_clearances
from tubeavoid.scenario import Scenario
from tubeavoid.sim import RunResult
from tubeavoid.sim.events import Event, event_lookup, extract_events, obstacle_tracks


def fmt_vec(p: Sequence[float]) -> str:
    # + 0.0 turns a rounded -0.0 into 0.0
    return "(" + ", ".join(f"{round(float(v), 1) + 0.0:.1f}" for v in p) + ")"


def fmt_time(t: float | None) -> str:
    return "—" if t is None else f"{t:.2f} s"


class Facts:
    """Read-only queries on one run, for the explanations."""

    def __init__(
        self, run: str, result: RunResult, scenario: Scenario, full_duration: float
    ) -> None:
        self.run = run
        self.r = result
        self.scenario = scenario
        self.events = event_lookup(extract_events(result))
        self.tracks = obstacle_tracks(result)
        self.shortened = scenario.duration_s < full_duration - 1e-9
        self.algorithm = result.algorithm
        self.gparams = (
            scenario.params.guidance if result.algorithm == "tube" else scenario.params.cone
        )

    # basic lookups
    def ev(self, key: str, obstacle: int | None = None) -> Event | None:
        return self.events.get((key, obstacle))

    def t_of(self, key: str, obstacle: int | None = None) -> float | None:
        e = self.ev(key, obstacle)
        return None if e is None else e.time_s

    def in_run(self, t: float) -> bool:
        return 0.0 <= t <= float(self.r.t[-1]) + 1e-9

    def tick(self, t: float) -> int:
        return int(np.clip(np.rint(t / self.r.dt), 0, self.r.t.size - 1))

    def pos(self, t: float) -> str:
        p = self.r.position[self.tick(t)]
        return f"x = {p[0]:.1f} m, y = {p[1]:.1f} m, z = {p[2]:.1f} m"

    def sep(self, j: int, t: float) -> float:
        return float(self.r.separation[self.tick(t), j])

    def decision(self, t: float) -> int | None:
        d = self.r.dec_t
        if d.size == 0:
            return None
        g = int(np.argmin(np.abs(d - t)))
        return g if abs(d[g] - t) < 0.05 else None

    def track_ids(self, j: int) -> list[int]:
        return [int(tr["id"]) for tr in self.tracks[j]]

    def owner(self, tid: int) -> int | None:
        for j, trs in self.tracks.items():
            if any(tr["id"] == tid for tr in trs):
                return j
        return None

    def name(self, j: int) -> str:
        return f"obstacle {j + 1}" if len(self.r.radii) > 1 else "the obstacle"

    def track_list(self, j: int) -> str:
        parts = []
        for tr in self.tracks[j]:
            end = fmt_time(tr["removed_s"]) if tr["removed_s"] is not None else "end of run"
            parts.append(f"track {tr['id']} ({tr['first_detected_s']:.2f}–{end})")
        return ", ".join(parts) if parts else "no track"

    def threat_at(self, g: int, j: int) -> bool:
        return bool(np.isin(self.r.dec_threat_ids[g], self.track_ids(j)).any())

    def estimate_row(self, g: int, j: int) -> int | None:
        rows = np.flatnonzero((self.r.est_dec == g) & np.isin(self.r.est_track_id,
                                                              self.track_ids(j)))
        return int(rows[0]) if rows.size else None

    def predicted_clearance(self, g: int, j: int) -> float | None:
        """Eq. (4) clearance at decision g: min over [0, T_d] of distance - r_s, m."""
        i = self.estimate_row(g, j)
        if i is None:
            return None
        r = self.r.dec_uav_position[g]
        v = self.r.dec_uav_velocity[g]
        speed = float(np.linalg.norm(v))
        if speed < 1e-6:
            return None
        horizon = self.gparams.detect_horizon
        clear = path_clearances(
            r,
            (r + v * horizon)[None, :],
            self.r.est_position[i][None],
            self.r.est_velocity[i][None],
            self.r.est_acceleration[i][None],
            self.r.est_radius[i : i + 1],
            speed,
            self.gparams.detect_step,
        )
        return float(clear[0])

    def removal_case(self, t: float) -> str:
        k = np.flatnonzero(np.abs(self.r.step_t - t) < 1e-6)
        return str(self.r.step_cl_case[k[0]]) if k.size else "?"

    def guidance_state(self, t: float) -> str:
        """What guidance was doing at the decision nearest t."""
        g = self.decision(t)
        if g is None:
            return "no guidance decision logged then"
        if not self.r.dec_avoid[g]:
            return "guidance was flying to the goal (no collision course)"
        fb = str(self.r.dec_fallback[g])
        if fb == "escape":
            a, b = self.escape_span_around(g)
            return (f"guidance was using the escape fallback ({a:.2f}–{b:.2f} s: the vehicle "
                    f"was inside an estimated r_s sphere)")
        if fb:
            return f"guidance was avoiding with the {fb} fallback"
        j = self.owner(int(self.r.dec_source_track[g]))
        src = self.name(j) if j is not None else f"track {self.r.dec_source_track[g]}"
        return f"guidance was avoiding, aiming point from {src}'s bounding tube"

    def escape_span_around(self, g: int) -> tuple[float, float]:
        """First and last decision time of the run of escape decisions containing g."""
        esc = self.r.dec_fallback == "escape"
        a = b = g
        while a > 0 and esc[a - 1]:
            a -= 1
        while b + 1 < esc.size and esc[b + 1]:
            b += 1
        return float(self.r.dec_t[a]), float(self.r.dec_t[b])

    def escape_span(self) -> tuple[float, float] | None:
        esc = np.flatnonzero(self.r.dec_fallback == "escape")
        if esc.size == 0:
            return None
        return float(self.r.dec_t[esc[0]]), float(self.r.dec_t[esc[-1]])

    def last_scan_with_returns(self, j: int) -> float | None:
        hits = np.flatnonzero(self.r.scan_points_per_obstacle[:, j] > 0)
        return float(self.r.scan_t[hits[-1]]) if hits.size else None

    def radius_deficit(self, j: int, t: float) -> str:
        """Sentence on the track's r_s against truth radius + margin at the decision nearest t."""
        g = self.decision(t)
        if g is None:
            return ""
        i = self.estimate_row(g, j)
        if i is None:
            # the latest decision before t that had an estimate of j
            rows = np.flatnonzero(np.isin(self.r.est_track_id, self.track_ids(j))
                                  & (self.r.dec_t[self.r.est_dec] <= t + 1e-9))
            if rows.size == 0:
                return f"guidance had no estimate of {self.name(j)} up to then"
            last = float(self.r.dec_t[self.r.est_dec[rows[-1]]])
            return (f"guidance had no estimate of {self.name(j)} at that time "
                    f"(last one at {last:.2f} s)")
        want = float(self.r.radii[j] + self.r.safety_margin_m)
        r_s = float(self.r.est_radius[i])
        if r_s < want - 0.05:
            return (f"the track's r_s was {r_s:.2f} m, less than the true radius plus margin "
                    f"({want:.2f} m): the sphere was only partly seen")
        return ""
