"""Optional parameter groups of the fit: tensors optimised besides the Gaussians (the shading, the
extrinsic correction, the unseen background), each with its own optimiser.

A group registers with the :class:`~.trainer.Fitter` (``Fitter.register``), which steps, zeroes and
checkpoints every registered group the same way; the code that needs a group's tensors keeps a
reference to them.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any


@dataclass
class ParamGroup:
    """One optional group: ``tensors`` (name -> ``torch.nn.Parameter``) and the ``optimiser`` over them."""

    name: str
    tensors: dict[str, Any]
    optimiser: Any
    #: run after each optimiser step, e.g. to clamp the tensors to their valid range; None: nothing
    project: Callable[[], None] | None = None

    @classmethod
    def adam(cls, name: str, tensors: dict[str, Any], lr: float,
             project: Callable[[], None] | None = None) -> ParamGroup:
        """A group optimised by one Adam at step ``lr`` (the fit's optional groups all are)."""
        from .adam import Adam

        return cls(name, tensors, Adam(list(tensors.values()), lr=lr), project)

    def step(self) -> None:
        """Apply the optimiser step, then :attr:`project`, and clear the gradients."""
        self.optimiser.step()
        self.optimiser.zero_grad(set_to_none=True)
        if self.project is not None:
            self.project()

    def state_dict(self) -> dict[str, Any]:
        """Tensors and optimiser state, as a checkpoint holds them."""
        return {"tensors": {k: v.detach().clone() for k, v in self.tensors.items()},
                "optimiser": self.optimiser.state_dict()}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore :meth:`state_dict` in place (the optimiser keeps its references to the tensors)."""
        import torch

        with torch.no_grad():
            for k, v in self.tensors.items():
                v.copy_(state["tensors"][k])
        self.optimiser.load_state_dict(state["optimiser"])
