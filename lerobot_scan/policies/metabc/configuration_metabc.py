"""Configuration of the meta-BC baseline (BC trained with MAML or DAML) of the SCAN paper (AAAI 2022)."""

from __future__ import annotations

from dataclasses import dataclass

from lerobot.configs import PreTrainedConfig

from ..common.config import DemoConditionedConfig

ALGORITHMS = ("maml", "daml")


@PreTrainedConfig.register_subclass("metabc")
@dataclass
class MetaBCConfig(DemoConditionedConfig):
    """Configuration of meta-BC: the BC architecture of :class:`DemoConditionedConfig` (no task embedding)
    meta-trained so that a few gradient steps on the K demonstrations of an environment adapt it.

    Defaults: one inner step as in the one-shot imitation of Finn et al. 2017 (arxiv.org/abs/1709.04905) and
    DAML (Yu et al. 2018, arxiv.org/abs/1802.01557); the inner step size and the size of DAML's temporal
    convolutions are not given by the SCAN paper and were chosen small for the CPU preset.

    Notes on the inputs and outputs:
        - ``algorithm="maml"`` (same expert) adapts on the demos' frames, crops, states and expert actions, so
          the demo dataset must hold ``crop_key``, ``observation.state`` and ``action`` recorded with the
          agent's robot. ``algorithm="daml"`` (different expert) adapts on the demos' frames only.
        - Only the ActorNet action head is adapted; see :mod:`.modeling_metabc`.

    Args:
        algorithm: "maml" or "daml".
        inner_steps: gradient steps of the inner loop in meta-training.
        inner_lr: step size alpha of the inner loop.
        test_inner_steps: gradient steps on the K demos before acting in a novel environment; None =
            `inner_steps`.
        first_order: FOMAML: ignore the second-order terms of the meta-gradient (MAML only; DAML's learned
            loss gets its gradient only through them).
        daml_hidden_dim: channels of DAML's learned temporal adaptation loss.
        daml_kernel_size: temporal kernel (odd) of DAML's learned loss.
        daml_num_layers: temporal convolutions of DAML's learned loss.
    """

    algorithm: str = "maml"
    inner_steps: int = 1
    inner_lr: float = 0.01
    test_inner_steps: int | None = None
    first_order: bool = False
    daml_hidden_dim: int = 32
    daml_kernel_size: int = 5
    daml_num_layers: int = 2
    # The inner step alpha is tied to the scale of the MAML inner loss (the action head's NLL, ~1/sigma^2):
    # keep sigma's initial value at 1, the scale alpha = 0.01 was chosen for (the shared default is -2).
    init_log_sigma: float = 0.0

    def __post_init__(self):
        super().__post_init__()
        if self.algorithm not in ALGORITHMS:
            raise ValueError(f"`algorithm` must be one of {list(ALGORITHMS)}. Got {self.algorithm!r}.")
        if self.test_inner_steps is None:
            self.test_inner_steps = self.inner_steps
        if self.inner_steps < 1 or self.test_inner_steps < 1:
            raise ValueError(
                f"`inner_steps` and `test_inner_steps` must be >= 1. Got {self.inner_steps}, "
                f"{self.test_inner_steps}."
            )
        if not self.demo_grad:
            raise ValueError("`demo_grad=False` is for SCAN, TaskEmb and TANet: meta-BC adapts on its demo.")
        if self.inner_lr <= 0:
            raise ValueError(f"`inner_lr` must be positive. Got {self.inner_lr}.")
        if self.algorithm == "daml" and self.first_order:
            raise ValueError(
                "`first_order=True` with `algorithm='daml'` would never train the learned adaptation loss "
                "(its only gradient is second order)."
            )
        if self.daml_kernel_size % 2 == 0 or self.daml_num_layers < 1:
            raise ValueError(
                f"`daml_kernel_size` must be odd and `daml_num_layers` >= 1. Got {self.daml_kernel_size}, "
                f"{self.daml_num_layers}."
            )
