"""Engine configuration: weights, rounds, threshold, decay and the Maes parameters.

Nothing numeric about action selection is a constant in code: every figure the
engines use comes from an :class:`EngineConfig`.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum


class Variant(StrEnum):
    """Which spreading rule the engine applies (both use the same threshold selection)."""

    WEIGHTED = "weighted"
    """SPEC §2 Eq (1)–(2): weights w_e, w_g, w_p, w_s, w_c on count-valued link matrices."""
    MAES = "maes"
    """Maes' normalised rule: φ, γ, δ divided among the behaviours sharing a proposition."""


@dataclass(frozen=True, slots=True)
class EngineConfig:
    """Every parameter of action selection.

    Weighted variant (SPEC §2):

    * ``w_e``, ``w_g`` — Eq (1) weights of true preconditions and of active goals
      (a goal is active while its proposition is false);
    * ``w_p``, ``w_s``, ``w_c`` — Eq (2) weights of predecessor, successor and
      conflictor links;
    * ``activation_max`` — activation is clipped to ``[0, activation_max]`` after Eq (1)
      and after every spreading round;
    * ``decay`` — fraction of last step's activation lost before Eq (1) adds this step's
      input, in [0, 1]; 1 forgets everything (Eq (1) exactly), 0 keeps it all.

    Maes variant (her 1989 paper; example values in :meth:`maes`):

    * ``phi`` (φ) — energy a true proposition injects; ``gamma`` (γ) — energy a goal
      injects; ``delta`` (δ) — energy a protected (achieved) goal takes away;
    * ``pi`` (π) — the mean activation level: when the mean exceeds π after a step,
      every activation is scaled down so that the mean equals π (her decay);
      ``decay`` and ``activation_max`` are not used.

    Both variants:

    * ``rounds`` — spreading rounds of Eq (2) per step (0 = Eq (1) only);
    * ``theta`` (θ) — the selection threshold; ``theta_lowering`` — the fraction θ is
      lowered by in each round where no executable behaviour is above it (SPEC: 10%);
    * ``max_lowerings`` — how many lowerings a step may try before it gives up and
      selects nothing (only possible when every executable activation is ~0);
    * ``tolerance`` — activations closer than this count as equal (ties go to the
      behaviour defined first) and must exceed θ by more than this, so that rounding
      in the last bits never changes a selection.
    """

    variant: Variant = Variant.WEIGHTED
    w_e: float = 1.0
    w_g: float = 2.0
    w_p: float = 0.3
    w_s: float = 0.3
    w_c: float = 0.1
    rounds: int = 3
    theta: float = 3.0
    theta_lowering: float = 0.1
    max_lowerings: int = 200
    activation_max: float = 100.0
    decay: float = 0.5
    phi: float = 20.0
    gamma: float = 70.0
    delta: float = 50.0
    pi: float = 20.0
    tolerance: float = 1e-9

    def __post_init__(self) -> None:
        for name in ("w_e", "w_g", "w_p", "w_s", "w_c", "phi", "delta", "tolerance"):
            if getattr(self, name) < 0:
                raise ValueError(f"EngineConfig.{name} must be >= 0, got {getattr(self, name)}")
        for name in ("theta", "activation_max", "gamma", "pi"):
            if getattr(self, name) <= 0:
                raise ValueError(f"EngineConfig.{name} must be > 0, got {getattr(self, name)}")
        if self.rounds < 0:
            raise ValueError(f"EngineConfig.rounds must be >= 0, got {self.rounds}")
        if self.max_lowerings < 0:
            raise ValueError(f"EngineConfig.max_lowerings must be >= 0, got {self.max_lowerings}")
        if not 0.0 < self.theta_lowering < 1.0:
            raise ValueError(
                f"EngineConfig.theta_lowering must be in (0, 1), got {self.theta_lowering}"
            )
        if not 0.0 <= self.decay <= 1.0:
            raise ValueError(f"EngineConfig.decay must be in [0, 1], got {self.decay}")

    @classmethod
    def maes(cls) -> EngineConfig:
        """Maes' normalised variant with her example parameters (θ=45, π=20, φ=20, γ=70, δ=50).

        One spreading round per step, as in her algorithm, where activation builds up
        over successive steps.
        """
        return cls(
            variant=Variant.MAES, theta=45.0, pi=20.0, phi=20.0, gamma=70.0, delta=50.0, rounds=1
        )
