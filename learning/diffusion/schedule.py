"""The noise schedule of the SE(3) diffusion, shared by training and sampling.

The variance-exploding SDE's marginal std(t) (``noise_std``) sets the training noise of the
denoising loss and, through ``step_size``, the Langevin step of the released annealing schedule
(thesis eq. 3.9): for annealing step i of T, phase = (T - i) / T + ``FINAL_PHASE`` and
c = base_step std(phase)^2 / std(``FINAL_PHASE``)^2. One owner, so training and sampling cannot
disagree (the role of diffusers' scheduler beside its pipeline).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch

# The last annealing phase, where the fit steps run and the final energies are read.
FINAL_PHASE = 1e-3


@dataclass
class DiffusionConfig:
    """Noise schedule shared by training and sampling (one owner, so they cannot disagree).

    Attributes:
        sigma: s of std(t) = sqrt((s^(2t) - 1) / (2 ln s)).
        t_min: smallest training time.
        translation_scale: k, 1/m: the diffusion runs in [k p, w], so std(t) is in units of
            1/k m. The released code multiplies every length by 8; here only the diffusion's
            coordinates are scaled (the encoder and the SDF stay metric). With k = 8 the
            final phase's std(1e-3) is 4 mm, not 3 cm: the precision of a grasp on a 5 mm wall.
        parametrisation: "score" (released): the network's output is the energy E and the loss
            L1(dE/dx~, z / std). "noise": the energy is the network's output divided by std(t)
            (E = E~ / std) and the loss L1(std dE/dx~, z) = L1(dE~/dx~, z), the noise
            prediction of NCSN/DDPM (``scaled_energy``, ``learning.diffusion.losses``). The
            score's target z / std grows 230x from t = 1 to t = 1e-5; a network asked for it
            directly learns nothing below t = 1e-2 (issue 25: 0.997x the zero score's loss).
    """

    sigma: float = 0.5
    t_min: float = 1e-5
    translation_scale: float = 8.0
    parametrisation: str = "score"

    def __post_init__(self) -> None:
        if self.parametrisation not in PARAMETRISATIONS:
            raise ValueError(
                f"diffusion.parametrisation is {self.parametrisation!r}; choose from "
                f"{', '.join(PARAMETRISATIONS)}"
            )


PARAMETRISATIONS = ("score", "noise")


def noise_std(t: torch.Tensor, sigma: float = 0.5) -> torch.Tensor:
    """Marginal std of the variance-exploding SDE at time t in (0, 1].

    std(t) = sqrt((s^(2t) - 1) / (2 ln s)) with s = ``sigma`` (0.5 in the released CGDF).
    """
    log_sigma = math.log(sigma)
    return torch.sqrt((torch.exp(2 * t * log_sigma) - 1) / (2 * log_sigma))


def scaled_energy(
    network_energy: torch.Tensor, t: torch.Tensor, diffusion: DiffusionConfig
) -> torch.Tensor:
    """The energy E at times t of the network's output E~ (same shape as t): E~ itself
    ("score") or E~ / std(t) ("noise", ``DiffusionConfig.parametrisation``).

    Every learner's loss and sampler read the energy through this, so that training and
    sampling cannot disagree about what the network outputs.
    """
    if diffusion.parametrisation == "score":
        return network_energy
    return network_energy / noise_std(t.to(network_energy), diffusion.sigma)


def step_size(phase: float, sampler, diffusion: DiffusionConfig) -> float:
    """Langevin step c at a phase: base_step std(phase)^2 / std(1e-3)^2.

    ``sampler``: any sampler config with ``base_step``.
    """
    std = noise_std(torch.tensor([phase, FINAL_PHASE], dtype=torch.float64), diffusion.sigma)
    return float(sampler.base_step * (std[0] / std[1]) ** 2)


@dataclass(frozen=True)
class LangevinStep:
    """One update of a Langevin sampler: x <- x - step g + noise eps (``learning.diffusion.
    langevin.run_langevin``).

    Attributes:
        stage: "anneal", "fit" or (DAGDiff) "refine". phase: the diffusion time the energy and
            the heads are evaluated at.
        step: multiplier of -g. noise: std of the added N(0, I) noise (0: noise-free).
        energy_weight, fc_weight, collision_weight, separation_weight: w_E, w_FC, w_C, w_S of
            DAGDiff's guided g (CGDF's g is the energy's gradient: w_E = 1, the others 0).
    """

    stage: str
    phase: float
    step: float
    noise: float
    energy_weight: float = 1.0
    fc_weight: float = 0.0
    collision_weight: float = 0.0
    separation_weight: float = 0.0


def annealing(sampler, diffusion: DiffusionConfig) -> list[LangevinStep]:
    """The released annealing schedule (thesis eq. 3.9), every update in order.

    Annealing step i of T = ``sampler.steps``: phase = (T - i) / T + ``FINAL_PHASE``,
    c = ``step_size(phase)``, ``sampler.inner_steps`` updates of step c / 2 and noise
    sqrt(c) / 2; then ``sampler.fit_steps`` noise-free updates at the final phase of step
    ``fit_step_size`` / 2.
    """
    steps = []
    T = sampler.steps
    for i in range(T):
        phase = (T - i) / T + FINAL_PHASE
        c = step_size(phase, sampler, diffusion)
        steps += [LangevinStep("anneal", phase, c / 2, c**0.5 / 2)] * sampler.inner_steps
    fit = LangevinStep("fit", FINAL_PHASE, sampler.fit_step_size / 2, 0.0)
    return steps + [fit] * sampler.fit_steps
