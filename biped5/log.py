"""Walk log: what the plant recorded, saved and loaded as NPZ without pickle.

Every array has one row per plant sample (index ``k``, time ``t[k]``) unless its name
starts with ``event_`` (one row per event), ``nmpc_`` (one row per control step) or
``impact_`` (one row per impact; absent from logs written before they existed).
Positions are world coordinates ``(x, height)`` in the walking plane [m]: x forward, the
second component is the paper's y (the URDF's z).

Physical legs keep their identity across relabellings: ``stance_leg[k]`` is 0 when leg A
is the model's stance leg (chain rooted at its ankle), 1 when leg B is.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import zipfile
from pathlib import Path

import numpy as np

from .errors import Biped5Error
from .state import Phase
from .terrain import Terrain


class LogError(Biped5Error, ValueError):
    """A file given as a walk log is missing or is not one."""


#: [m] a jump of ``stance_ankle_x`` larger than this is a step (it is piecewise
#: constant: only an impact's relabelling moves it).
STEP_JUMP_TOLERANCE = 1e-9

#: Order of the rows of ``points``: SPEC section 1's chain from the stance ankle.
POINT_NAMES = ("stance_ankle", "stance_knee", "hip", "torso_top", "swing_knee", "swing_ankle")

#: Physical legs; index = the ``stance_leg`` value when that leg is the stance leg.
LEGS = ("leg_a", "leg_b")

#: name -> (per-sample trailing shape, dtype) of the sample arrays.
SAMPLE_FIELDS = {
    "t": ((), float),  # [s]
    "phase": ((), np.int8),  # Phase.DSP or Phase.SSP
    "stance_leg": ((), np.int8),  # 0: leg A is stance, 1: leg B is stance
    "q": ((5,), float),  # Pinocchio joint angles [rad] (SPEC section 1)
    "v": ((5,), float),  # joint velocities [rad/s]
    "torque": ((5,), float),  # controller torque held on each joint [N m]
    "disturbance": ((5,), float),  # external generalized torque T_ext [N m]
    "stance_ankle_x": ((), float),  # x_b [m]
    "points": ((6, 2), float),  # POINT_NAMES in world (x, height) [m]
    "com": ((2,), float),  # centre of mass [m]
    "com_velocity": ((2,), float),  # [m/s]
    "stance_force": ((2,), float),  # ground reaction on the stance foot (x, vertical) [N]
    "stance_cop_x": ((), float),  # centre of pressure of the stance foot [m]
    "rear_force": ((2,), float),  # ground reaction on the rear foot in DSP, 0 in SSP [N]
    "support_min": ((), float),  # support area [support_min, support_max] [m]
    "support_max": ((), float),
    "support_margin": ((), float),  # signed distance of CoM x to the nearest edge [m]
    "constraint_error": ((), float),  # |Phi| of the DSP rear-foot constraint, 0 in SSP [m]
}

EVENT_FIELDS = {"event_time": float, "event_kind": str}  # kinds: liftoff, impact, push_start, push_end, fall

#: name -> (per-impact trailing shape, dtype); docs/contact.md gives the impact rules.
IMPACT_FIELDS = {
    "impact_time": ((), float),  # [s]
    "impact_landing_x": ((), float),  # world x of the landing ankle [m]
    "impact_rule": ((), "<U3"),  # "dsp": both feet on the ground after (a); "ssp": straight to SSP (b)
    "impact_landing_speed": ((), float),  # |swing ankle velocity| just before [m/s]
    "impact_landing_velocity": ((2,), float),  # swing ankle velocity just before (x, vertical) [m/s]
    "impact_landing_impulse": ((2,), float),  # ground impulse on the landing foot (x, vertical) [N s]
    "impact_friction_ratio": ((), float),  # |P_x| / P_z of the landing impulse [-] (inf if P_z <= 0)
    "impact_rear_impulse": ((2,), float),  # ground impulse on the old stance foot [N s] (0 for "ssp")
    "impact_rear_velocity": ((2,), float),  # old stance ankle velocity just after [m/s] (0 for "dsp")
}

NMPC_FIELDS = {
    "nmpc_time": float,  # control instant [s]
    "nmpc_phase": np.int8,
    "nmpc_status": np.int8,  # sqp.SolveStatus: 0 converged, 1 iteration cap, 2 failed (fallback used), 3 stopped (a QP failed after an accepted step)
    "nmpc_iterations": np.int32,
    "nmpc_cost": float,
    "nmpc_violation": float,  # max hard-constraint violation of the accepted plan (its row's unit)
    "nmpc_ms": float,  # wall time of the solve [ms]
    "nmpc_qp_solves": np.int32,  # QPs the solve solved (sqp.SolveReport.qp_solves)
    "nmpc_violated_row": "<U64",  # the constraint block of the applied plan's largest violated row ("" none; Evaluation.most_violated)
    "nmpc_soft_violation": float,  # max violation of a soft row (C53) of the accepted plan [m/s]
    "nmpc_soft_row": "<U64",  # its block ("" none; Evaluation.most_violated_soft)
    "nmpc_push_estimate": float,  # the observer's external torque on joint 1 [N m] (in the prediction only with estimate_push)
    "nmpc_push_margin": float,  # the push margin the applied plan holds [N m] (C39: the full one or the relaxed one;
    # with the relaxed one, cost and violation are the relaxed problem's, iterations both solves')
}


@dataclasses.dataclass
class WalkLog:
    """Arrays of one walk plus a JSON-able ``meta`` dict (config, fall time and reason)."""

    arrays: dict[str, np.ndarray]
    meta: dict

    def __getattr__(self, name: str) -> np.ndarray:
        try:
            return self.__dict__["arrays"][name]
        except KeyError:
            raise AttributeError(name) from None

    @property
    def n_samples(self) -> int:
        return len(self.arrays["t"])

    def setting(self, table: str, name: str, default=None):
        """The run's ``[table] name`` as ``meta["config"]`` records it, else ``default`` (a log
        that does not record it: an old or a hand-made one)."""
        return ((self.meta.get("config") or {}).get(table) or {}).get(name, default)

    @property
    def terrain(self) -> Terrain:
        """The ground the run walked on (``[plant.terrain]`` of its config; flat for a log
        that does not record one)."""
        recorded = self.setting("plant", "terrain") or {}
        return Terrain(recorded.get("spec", "flat"), tuple(map(tuple, recorded.get("points", ()))))

    def events(self, kind: str) -> np.ndarray:
        """Times [s] of the events of one kind."""
        return self.arrays["event_time"][self.arrays["event_kind"] == kind]

    def _step_indices(self) -> np.ndarray:
        """Indices ``k`` such that ``stance_ankle_x`` changes between samples k and k + 1."""
        return np.flatnonzero(np.abs(np.diff(self.stance_ankle_x)) > STEP_JUMP_TOLERANCE)

    def step_lengths(self) -> np.ndarray:
        """Length of every completed step, in walking order.

        A step is an impact relabelling: L = x_b(after) - x_b(before) (SPEC section 5),
        read as the jumps of the piecewise-constant ``stance_ankle_x`` between
        consecutive samples.

        Returns:
            Step lengths [m], shape (n_steps,). Empty if the robot never landed a step.
        """
        return np.diff(self.stance_ankle_x)[self._step_indices()]

    def step_times(self) -> np.ndarray:
        """Time of every completed step, matching ``step_lengths`` one to one.

        Each jump of ``stance_ankle_x`` between samples k and k + 1 is dated by the
        recorded ``impact`` event inside [t_k, t_k+1] (the located impact time); if the
        log has no such event, by t_k+1, the first sample after the jump.

        Returns:
            Step times [s], shape (n_steps,).
        """
        jumps = self._step_indices()
        before, after = self.t[jumps], self.t[jumps + 1]
        impacts = np.sort(self.events("impact"))
        if impacts.size == 0:
            return after.astype(float)
        latest = np.searchsorted(impacts, after, side="right") - 1  # last impact <= t_k+1
        candidate = impacts[np.maximum(latest, 0)]
        matched = (latest >= 0) & (candidate >= before)
        return np.where(matched, candidate, after)

    def single_supports(self) -> list[dict]:
        """Every single support of the run, split at the pass (the swing ankle reaching the
        stance ankle's x: eq. 7's V turns from 1 to 2), as the samples show it.

        Each entry: ``start`` (first SSP sample), ``passed`` (first sample at or past the
        stance ankle, or None) and ``end`` (first sample after it, the touchdown, or None if
        the run ended in it) [s]; ``com`` at each of them, from the stance ankle [m] (None
        where the instant is); ``swing_behind`` the swing ankle's x from the stance ankle at
        the start [m] (negative: behind); ``swing_height_at_pass`` and ``swing_height_max``
        [m] (world heights of the swing ankle). What sets the step length is read off
        these.
        """
        t, ssp = self.t, self.phase == Phase.SSP
        stance_x = self.points[:, POINT_NAMES.index("stance_ankle"), 0]
        swing = self.points[:, POINT_NAMES.index("swing_ankle")]
        com = self.com[:, 0] - stance_x
        edges = np.diff(np.concatenate(([0], ssp.astype(int), [0])))

        def at(i, values):
            return None if i is None else float(values[i])

        supports = []
        for first, stop in zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)):  # SSP samples [first, stop)
            ahead = np.flatnonzero(swing[first:stop, 0] >= stance_x[first:stop])
            passed = first + int(ahead[0]) if ahead.size else None
            end = stop if stop < self.n_samples else None
            supports.append({
                "start": float(t[first]), "passed": at(passed, t), "end": at(end, t),
                "com": {"start": float(com[first]), "passed": at(passed, com),
                        "end": at(stop - 1, com) if end is not None else None},
                "swing_behind": float(swing[first, 0] - stance_x[first]),
                "swing_height_at_pass": at(passed, swing[:, 1]),
                "swing_height_max": float(swing[first:stop, 1].max()),
            })
        return supports

    def leg_points(self) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """(ankle, knee) world positions of each physical leg at every sample.

        ``points`` follows the model's stance/swing labels, which swap at each impact;
        ``stance_leg`` undoes the swap, so these series have no relabelling jumps.

        Returns:
            ``{"leg_a": (ankle, knee), "leg_b": (ankle, knee)}``, each (n_samples, 2) [m].
        """
        p = self.points
        a_is_stance = (self.stance_leg == 0)[:, None]
        stance = (p[:, POINT_NAMES.index("stance_ankle")], p[:, POINT_NAMES.index("stance_knee")])
        swing = (p[:, POINT_NAMES.index("swing_ankle")], p[:, POINT_NAMES.index("swing_knee")])
        return {"leg_a": tuple(np.where(a_is_stance, s, w) for s, w in zip(stance, swing)),
                "leg_b": tuple(np.where(a_is_stance, w, s) for s, w in zip(stance, swing))}

    def save(self, path: str | Path) -> Path:
        """Write an NPZ (no pickled objects; ``meta`` stored as a JSON string) at exactly
        ``path`` (numpy would append ``.npz`` to a name without it)."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        with open(path, "wb") as file:
            np.savez_compressed(file, **self.arrays, meta_json=np.array(json.dumps(self.meta)))
        return path

    @classmethod
    def read(cls, path: str | Path) -> "WalkLog":
        """``load`` for a path a user gave: a missing, unreadable or foreign file is one
        LogError naming it, never numpy's or zipfile's own exception."""
        with _user_log(path) as data:
            return cls(_arrays(data), _meta(data))

    @staticmethod
    def read_meta(path: str | Path) -> dict:
        """The ``meta`` of a log a user gave (config, versions), without decompressing its
        arrays; the errors of ``read``."""
        with _user_log(path) as data:
            return _meta(data)

    @classmethod
    def load(cls, path: str | Path) -> "WalkLog":
        with np.load(Path(path), allow_pickle=False) as data:
            return cls(_arrays(data), _meta(data))


def _arrays(data) -> dict[str, np.ndarray]:
    return {k: data[k] for k in data.files if k != "meta_json"}


def _meta(data) -> dict:
    return json.loads(str(data["meta_json"])) if "meta_json" in data.files else {}


@contextlib.contextmanager
def _user_log(path: str | Path):
    """The opened NPZ of a walk log a user named, every failure (missing file, not an NPZ,
    a truncated member read inside the block, no sample fields) as one LogError."""
    path = Path(path)
    if not path.is_file():
        raise LogError(f"log file not found: {path}")
    try:
        with np.load(path, allow_pickle=False) as data:
            missing = [name for name in SAMPLE_FIELDS if name not in data.files]
            if missing:
                raise LogError(f"{path} is not a biped5 walk log (no {', '.join(missing)})")
            yield data
    except (OSError, EOFError, ValueError, KeyError, zipfile.BadZipFile) as error:
        if isinstance(error, LogError):
            raise
        raise LogError(f"{path} is not a readable biped5 log (an NPZ written by walk --log): "
                       f"{type(error).__name__}") from None


class LogRecorder:
    """Appends samples, events and NMPC statistics; ``finish()`` returns a WalkLog."""

    def __init__(self) -> None:
        self._samples: dict[str, list] = {k: [] for k in SAMPLE_FIELDS}
        self._events: list[tuple[float, str]] = []
        self._nmpc: dict[str, list] = {k: [] for k in NMPC_FIELDS}
        self._impacts: dict[str, list] = {k: [] for k in IMPACT_FIELDS}

    def sample(self, **values) -> None:
        for key in SAMPLE_FIELDS:
            self._samples[key].append(values[key])

    def event(self, time: float, kind: str) -> None:
        self._events.append((float(time), kind))

    def nmpc(self, **values) -> None:
        for key in NMPC_FIELDS:
            self._nmpc[key].append(values[key])

    def impact(self, **values) -> None:
        """One row of the IMPACT_FIELDS (every key required)."""
        for key in IMPACT_FIELDS:
            self._impacts[key].append(values[key])

    def finish(self, meta: dict | None = None) -> WalkLog:
        arrays = {}
        for key, (shape, dtype) in SAMPLE_FIELDS.items():
            rows = self._samples[key]
            arrays[key] = np.array(rows, dtype=dtype).reshape((len(rows),) + shape)
        arrays["event_time"] = np.array([e[0] for e in self._events], dtype=float)
        arrays["event_kind"] = np.array([e[1] for e in self._events], dtype="<U16")
        for key, dtype in NMPC_FIELDS.items():
            arrays[key] = np.array(self._nmpc[key], dtype=dtype)
        for key, (shape, dtype) in IMPACT_FIELDS.items():
            rows = self._impacts[key]
            arrays[key] = np.array(rows, dtype=dtype).reshape((len(rows),) + shape)
        return WalkLog(arrays, dict(meta or {}))
