"""rl2's energy-management environment for active distribution networks, as gymnasium
environments.

The physics (device mapping and limits, AC power flow, cost, the penalties of eq. 24,
VVR/BVR, the reference policies, the safety shield) is rl2's Rust engine, called through
the extension module ``rl2._rl2`` exactly as ``rl2 simulate`` and ``rl2 train`` call it;
this file only adapts it to gymnasium (spaces, seeding, argument checks).

- :class:`AdnEnv` -- one feeder as a ``gymnasium.Env``; registered as ``rl2/ieee33-v0``
  and ``rl2/ieee69-v0``.
- :class:`AdnVecEnv` -- n copies stepped in one call (a ``gymnasium.vector.VectorEnv``).
- :class:`IdlePolicy`, :class:`RulePolicy` and :func:`simulate` -- the reference policies
  and a whole day's summary, the same numbers as ``rl2 simulate --json``.
- :func:`check_penalty` -- the verification of ``rl2 penalty check``.

Finding a case: ``case`` is a scenario directory (holding ``scenario.json``), absolute or
relative to the working directory. A relative path that does not exist there is looked up
under ``$RL2_CASES``, then under the ``cases/`` directory of the repository the package
was built from, then among the shipped cases compiled into the extension (``ieee33``,
``ieee69``; unpacked on first use under ``$XDG_CACHE_HOME/rl2/<version>/cases``, by
default ``~/.cache/...``, with their licence notes), each as a name (``"ieee33"``) and as
a repository path (``"cases/ieee33"``). Bad arguments raise ``ValueError`` with the
engine's reason.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any, Optional, Sequence, Union

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from . import _rl2
from ._rl2 import PenaltyVerificationError

__all__ = [
    "AdnEnv",
    "AdnVecEnv",
    "IdlePolicy",
    "RulePolicy",
    "MpcPolicy",
    "ReferencePolicy",
    "PenaltyVerificationError",
    "check_penalty",
    "find_case",
    "simulate",
]

__version__ = _rl2.VERSION

PathLike = Union[str, "os.PathLike[str]"]
#: A penalty design: None (rl2's default L2 design, as ``rl2 train`` without
#: ``--penalty``), a dict ``{"voltage_penalty": {"formula": ...}, "branch_penalty": {...}}``,
#: JSON text of one, or the path of a design file (as ``rl2 train --penalty`` takes it).
Penalty = Union[None, dict, PathLike]


def find_case(case: PathLike) -> str:
    """The scenario directory ``case`` names (see the module doc for the lookup order).

    A case found nowhere is returned as given: the engine then raises ``ValueError``
    naming the file it could not read.
    """
    p = Path(case).expanduser()
    if p.exists() or p.is_absolute():
        return str(p)
    roots = [r for r in (os.environ.get("RL2_CASES"), _rl2.SOURCE_CASES) if r]
    for root in roots:
        found = _case_under(Path(root), p)
        if found:
            return found
    # The cases compiled into the extension, unpacked once (a case's scenario.json is
    # written last, so its presence means the case is whole).
    if p.parts and (p.parts[-1] in _BUNDLED_CASES):
        bundle = _bundle_dir()
        found = _case_under(bundle, p)
        if found is None:
            found = _case_under(Path(_rl2.unpack_bundled_cases(str(bundle))), p)
        return found or str(p)
    return str(p)


#: The scenarios the extension carries (python/src/bundled.rs).
_BUNDLED_CASES = ("ieee33", "ieee69")


def _case_under(root: Path, p: Path) -> Optional[str]:
    for candidate in (root / p, root.parent / p):
        if (candidate / "scenario.json").is_file() or candidate.is_file():
            return str(candidate.resolve())
    return None


def _bundle_dir() -> Path:
    cache = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(cache) / "rl2" / __version__ / "cases"


def _penalty_args(penalty: Penalty) -> dict:
    if penalty is None:
        return {}
    if isinstance(penalty, dict):
        return {"penalty_json": json.dumps(penalty)}
    if isinstance(penalty, str) and penalty.lstrip().startswith("{"):
        return {"penalty_json": penalty}
    if isinstance(penalty, (str, os.PathLike)):
        return {"penalty_file": os.fspath(penalty)}
    raise ValueError(
        "penalty must be None, a design dict, JSON text or a design file path, "
        f"not {type(penalty).__name__}"
    )


def _spaces(obs_dim: int, action_dim: int):
    obs = spaces.Box(-np.inf, np.inf, shape=(obs_dim,), dtype=np.float32)
    act = spaces.Box(-1.0, 1.0, shape=(action_dim,), dtype=np.float32)
    return obs, act


def _as_float64(a: Any, what: str) -> np.ndarray:
    try:
        return np.asarray(a, dtype=np.float64)
    except (TypeError, ValueError) as e:
        raise ValueError(f"{what} must be an array of numbers: {e}") from None


class AdnEnv(gym.Env):
    """One day (96 steps of 15 min) of energy management on a feeder: the MDP of the
    paper's Section III.A as rl2's engine runs it.

    Parameters
    ----------
    case : scenario directory (see :func:`find_case`), e.g. ``"cases/ieee33"``.
    penalty : the design of eq. (24)'s penalties (see :data:`Penalty`). It is verified on
        the scenario's limits as ``rl2 penalty check --case`` verifies it; a design that
        fails raises :class:`PenaltyVerificationError` whose message is the report.
    day : ``"YYYY-MM-DD"`` to run every episode on that day without noise; None (default)
        draws a training day with the scenario's load noise at each reset.
    observation : ``"tariff"`` (rl2's default), ``"paper"`` (eq. 21 plus time and price),
        ``"calendar"`` (tariff plus the season and the weekend) or ``"storage"`` (tariff
        plus each battery's spread powers).
    shield : put rl2's AC power-flow safety shield in front of every action.

    Spaces: observations ``Box(-inf, inf, (d,), float32)`` with the entry names in
    :attr:`observation_names`; actions ``Box(-1, 1, (8,), float32)`` = (DG P x2, DG Q x2,
    BESS P x2, PV Q x2), mapped onto the device ratings and clipped to the equipment
    constraints by the engine. Any float dtype is accepted; a wrong shape, NaN or inf
    raises ``ValueError``.

    ``step`` returns ``(obs, r', terminated, truncated, info)``: r' is the final reward of
    eq. (24); ``truncated`` after the day's last step, ``terminated`` when the power flow
    fails. ``info`` holds ``cost_k`` (the step's cost, k), ``reward`` (r = -cost_k),
    ``voltage_penalty`` and ``branch_penalty`` (as subtracted in eq. 24), ``vvr``, ``bvr``,
    ``voltage_violations``, ``branch_violations``, ``pf_failed``, ``min_vm_pu``,
    ``max_vm_pu``, ``p0_mw``, ``loss_mw``, ``exogenous_cost_k``, ``step``, and with the
    shield ``shield_intervened``, ``shield_safe``, ``shield_action_distance``,
    ``shield_cost_change_k``.
    """

    metadata = {"render_modes": []}

    def __init__(
        self,
        case: PathLike = "cases/ieee33",
        penalty: Penalty = None,
        day: Optional[str] = None,
        observation: str = "tariff",
        shield: bool = False,
        render_mode: Optional[str] = None,
    ):
        if render_mode is not None:
            raise ValueError(f"render_mode {render_mode!r} is not supported (there is none)")
        self.case = find_case(case)
        self._engine = _rl2.Engine(
            self.case, observation=observation, day=day, shield=shield, **_penalty_args(penalty)
        )
        self.observation_space, self.action_space = _spaces(
            self._engine.observation_dim, self._engine.action_dim
        )
        self.observation_names: list = self._engine.observation_names
        self.render_mode = None

    def reset(self, *, seed: Optional[int] = None, options: Optional[dict] = None):
        """Starts a day: ``options={"day": "YYYY-MM-DD"}`` for a named day (noise-free),
        else the day given at construction, else a training day drawn with noise from
        the generator ``seed`` sets (``gymnasium``'s ``np_random``)."""
        super().reset(seed=seed)
        day = (options or {}).get("day")
        episode_seed = int(self.np_random.integers(0, 2**63))
        obs = self._engine.reset(episode_seed, day)
        return obs, {"day": self._engine.day}

    def step(self, action):
        return self._engine.step(_as_float64(action, "action"))

    @property
    def day(self) -> str:
        """The day of the current episode."""
        return self._engine.day

    @property
    def test_day(self) -> str:
        return self._engine.test_day

    @property
    def validation_days(self) -> list:
        return self._engine.validation_days

    @property
    def steps(self) -> int:
        """Steps per day (T)."""
        return self._engine.steps

    def day_summary(self, policy: str = "agent") -> dict:
        """The summary of the episode so far: the keys of ``rl2 simulate --json``."""
        return json.loads(self._engine.day_summary(policy))


class ReferencePolicy:
    """A reference policy of the engine (``idle``, ``rule``, ``constant:X`` or
    ``mpc:FORECAST``): it acts on
    an :class:`AdnEnv`'s current state, not on the observation vector."""

    def __init__(self, name: str):
        self.name = name

    def act(self, env: gym.Env) -> np.ndarray:
        """The action for ``env``'s next step (float64, in [-1, 1])."""
        return env.unwrapped._engine.policy_action(self.name)

    __call__ = act


class IdlePolicy(ReferencePolicy):
    """DGs off, batteries idle, PV at unity power factor: the "do nothing" floor."""

    def __init__(self):
        super().__init__("idle")


class RulePolicy(ReferencePolicy):
    """Price-driven battery and DG, volt-var droop for reactive power (rl2's rule)."""

    def __init__(self):
        super().__init__("rule")


class MpcPolicy(ReferencePolicy):
    """Rolling-horizon MPC (``rl2 simulate --policy mpc:FORECAST``): every step it solves
    the DistFlow model to the end of the day from the measured state, with ``forecast``
    ``persistence``, ``profile``, ``oracle`` or ``noisy:SIGMA`` for the steps ahead, and
    applies the first step's set-points. A fraction of a second per step on ieee33."""

    def __init__(self, forecast: str = "persistence"):
        super().__init__(f"mpc:{forecast}")


def simulate(
    case: PathLike = "cases/ieee33",
    day: Optional[str] = None,
    policy: str = "idle",
    shield: bool = False,
) -> dict:
    """One day under a reference policy (default: the scenario's test day), no penalty:
    the summary dict of ``rl2 simulate --json`` (``cost_k``, ``vvr_mean``, ``bvr_mean``,
    violation counts, extreme voltages, ``steps``, ``pf_failures``, ``policy``,
    ``scenario``; with ``shield=True`` also ``shield``)."""
    return json.loads(_rl2.simulate(find_case(case), day=day, policy=policy, shield=shield))


def check_penalty(penalty: Penalty, case: PathLike = "cases/ieee33") -> str:
    """Verifies a design on a scenario's limits as ``rl2 penalty check --case`` does:
    the report when it passes; :class:`PenaltyVerificationError` (its message the
    report) when it fails."""
    passed, report = _rl2.check_penalty(find_case(case), **_penalty_args(penalty))
    if not passed:
        raise PenaltyVerificationError(report)
    return report


class AdnVecEnv(VectorEnv):
    """``n`` copies of :class:`AdnEnv` stepped in one call to the engine (the GIL released,
    the copies split over threads for n >= 16). Same arguments as :class:`AdnEnv`.

    ``step(actions)`` takes an ``(n, 8)`` array and returns ``(obs (n, d), r' (n,),
    terminated (n,), truncated (n,), info)`` with ``info`` a dict of ``(n,)`` arrays:
    ``cost_k``, ``voltage_penalty``, ``branch_penalty``, ``vvr``, ``bvr``, ``pf_failed``.
    Autoreset is gymnasium's next-step mode: a copy whose episode ended is reset by the
    following ``step`` (its row then holds the new episode's first observation, reward 0).
    """

    metadata = {"render_modes": [], "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(
        self,
        n: int,
        case: PathLike = "cases/ieee33",
        penalty: Penalty = None,
        day: Optional[str] = None,
        observation: str = "tariff",
        shield: bool = False,
    ):
        if not isinstance(n, (int, np.integer)) or n < 1:
            raise ValueError(f"n must be a positive integer, got {n!r}")
        self.case = find_case(case)
        self._engine = _rl2.VecEngine(
            self.case,
            int(n),
            observation=observation,
            day=day,
            shield=shield,
            **_penalty_args(penalty),
        )
        self.num_envs = int(n)
        self.single_observation_space, self.single_action_space = _spaces(
            self._engine.observation_dim, self._engine.action_dim
        )
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.observation_names: list = self._engine.observation_names
        self.render_mode = None

    def reset(
        self,
        *,
        seed: Union[None, int, Sequence[int]] = None,
        options: Optional[dict] = None,
    ):
        """Resets every copy: ``seed`` an int (seeds the batch's generator) or one seed
        per copy; ``options={"day": ...}`` as for :class:`AdnEnv`."""
        if seed is None or isinstance(seed, (int, np.integer)):
            super().reset(seed=None if seed is None else int(seed))
            seeds = [int(s) for s in self.np_random.integers(0, 2**63, size=self.num_envs)]
        else:
            seeds = [int(s) for s in seed]
        obs = self._engine.reset(seeds, (options or {}).get("day"))
        return obs, {}

    def step(self, actions):
        return self._engine.step(_as_float64(actions, "actions"))


for _name in ("ieee33", "ieee69"):
    gym.register(id=f"rl2/{_name}-v0", entry_point="rl2:AdnEnv", kwargs={"case": _name})
