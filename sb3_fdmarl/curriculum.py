"""Training curricula driven by team callbacks.

Traffic Junction's arrival rate rises from the level's start value to its end value while the team trains
(IC3Net's ``curr_start`` / ``curr_end``). The env itself only knows how far along the
curriculum it is, through ``env.unwrapped.set_training_progress(fraction)``; the callback below is what turns
the team's training steps into that fraction::

    from sb3_fdmarl import FDMARL
    from sb3_fdmarl.curriculum import ArrivalCurriculumCallback
    from sb3_fdmarl.envs import make

    team = FDMARL("MlpCommPolicy", lambda: make("traffic_junction-easy"), n_envs=16)
    team.learn(200_000, callback=ArrivalCurriculumCallback(curriculum_fraction=(0.0, 0.5)))
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from stable_baselines3.common.callbacks import BaseCallback

if TYPE_CHECKING:
    from sb3_fdmarl.team import FDMARL


class ArrivalCurriculumCallback(BaseCallback):
    """Move every training env copy's arrival rate along its curriculum as the team trains.

    The curriculum runs over a span ``[s0, s1]`` of the team's ``num_timesteps`` (env steps summed over env
    copies, as in SB3). Before the first step and after every lock-step env step, each env in
    ``team.envs`` gets ``env.unwrapped.set_training_progress(progress)`` with
    ``progress = clip((num_timesteps - s0) / (s1 - s0), 0, 1)`` (1 once ``num_timesteps >= s1`` when
    ``s0 == s1``); Traffic Junction then uses ``p = start + (end - start) * progress`` for the arrivals that
    follow, so the rate may change inside an episode. The span is given either as fractions of the
    ``total_timesteps`` of ``learn`` or as absolute timesteps.

    :param curriculum_fraction: ``(f0, f1)`` with ``0 <= f0 <= f1 <= 1``: the span is ``[f0, f1] *
        total_timesteps``. Ignored when ``curriculum_timesteps`` is given.
    :param curriculum_timesteps: ``(s0, s1)`` with ``0 <= s0 <= s1``: the span in team timesteps, independent of
        ``total_timesteps``.
    :param verbose: Verbosity; 1 prints the span at the start of training.
    :raises ValueError: If a span is malformed; at the start of training, if the model is not a team (no ``envs``
        list), or an env has no ``set_training_progress`` or drives its own curriculum (Traffic Junction built with
        ``curriculum_steps``).

    The callback records ``curriculum/progress`` in the team's logger. With ``learn(...,
    reset_num_timesteps=False)`` fractions refer to the grand total, as SB3's own progress does.
    """

    model: FDMARL  # type: ignore[assignment]

    def __init__(
        self,
        curriculum_fraction: tuple[float, float] = (0.0, 1.0),
        curriculum_timesteps: tuple[int, int] | None = None,
        verbose: int = 0,
    ) -> None:
        super().__init__(verbose)
        f0, f1 = curriculum_fraction
        if not 0.0 <= f0 <= f1 <= 1.0:
            raise ValueError(f"curriculum_fraction={curriculum_fraction!r} must be (f0, f1) with 0 <= f0 <= f1 <= 1.")
        if curriculum_timesteps is not None and not 0 <= curriculum_timesteps[0] <= curriculum_timesteps[1]:
            raise ValueError(f"curriculum_timesteps={curriculum_timesteps!r} must be (s0, s1) with 0 <= s0 <= s1.")
        self.curriculum_fraction = (float(f0), float(f1))
        self.curriculum_timesteps = curriculum_timesteps
        self.span: tuple[float, float] = (0.0, 0.0)
        self.progress = 0.0

    def _on_training_start(self) -> None:
        if not isinstance(getattr(self.model, "envs", None), list):
            raise ValueError(
                "ArrivalCurriculumCallback is a team callback (it needs the team's list of PettingZoo envs): "
                f"pass it to FDMARL.learn, not to {type(self.model).__name__}.learn."
            )
        for index, env in enumerate(self.model.envs):
            self.check_env(index, env)
        if self.curriculum_timesteps is not None:
            self.span = (float(self.curriculum_timesteps[0]), float(self.curriculum_timesteps[1]))
        else:
            total = self.locals["total_timesteps"]
            self.span = (self.curriculum_fraction[0] * total, self.curriculum_fraction[1] * total)
        if self.verbose >= 1:
            print(f"Arrival curriculum over team timesteps {self.span[0]:.0f} -> {self.span[1]:.0f}")
        self._update()

    def _on_step(self) -> bool:
        self._update()
        return True

    @staticmethod
    def check_env(index: int, env: Any) -> None:
        """Raise ``ValueError`` unless env copy ``index`` has a curriculum this callback can drive."""
        unwrapped = getattr(env, "unwrapped", env)
        if not callable(getattr(unwrapped, "set_training_progress", None)):
            raise ValueError(
                f"env copy {index} ({type(unwrapped).__name__}) has no set_training_progress(fraction): "
                "ArrivalCurriculumCallback only drives envs with an arrival curriculum, such as Traffic Junction."
            )
        if getattr(unwrapped, "curriculum_steps", None) is not None:
            raise ValueError(
                f"env copy {index} was built with curriculum_steps={unwrapped.curriculum_steps!r} and drives its own "
                "curriculum at every reset; build it with curriculum_steps=None to use ArrivalCurriculumCallback."
            )

    def _update(self) -> None:
        s0, s1 = self.span
        n = self.model.num_timesteps
        self.progress = float(n >= s1) if s1 == s0 else min(max((n - s0) / (s1 - s0), 0.0), 1.0)
        for env in self.model.envs:
            getattr(env, "unwrapped", env).set_training_progress(self.progress)
        remote = getattr(getattr(self.model, "vec_env", None), "set_training_progress", None)
        if remote is not None:  # copies stepped on env runners (FDMARL(env_runners=N)): theirs too
            remote(self.progress)
        self.logger.record("curriculum/progress", self.progress)
