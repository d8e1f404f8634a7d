"""The optimisable state of a run: the latent z, the albedo field, the background, and AdamW.

    coeffs = σ_AABB(z) = a + (b − a)·sigmoid(z)      (thesis Eqs. 4.9–4.10; ``optim.clip_box``)

z starts at ``z_init`` so the first render is the prior's mean shape. The optimiser is AdamW with
the thesis settings (β = (0.9, 0.99), ε = 1e-15, weight decay 0.01) and one parameter group per
learning rate: z (``lr_coefficients``), the hash-grid encoding (``lr_encoding``) and the MLPs of
the albedo and background fields (``lr_mlp``). Which parameters are "encoding" and which are
"MLP" is the field's business: it says so in ``parameter_groups()``. Weight decay applies to
every group, z included, as with the thesis' single AdamW: it pulls z weakly (lr·wd = 1e-4 per
step) toward z = 0, the middle of the box, which is the mean shape only for symmetric bounds.
"""

from __future__ import annotations

from typing import Iterator

import torch

from ..prior import box_activation, z_init
from .config import OptimConfig

__all__ = ["RunState"]


def _group_lr(name: str, optim: OptimConfig) -> float:
    return optim.lr_encoding if "encoding" in name else optim.lr_mlp


def _field_groups(module: torch.nn.Module | None, prefix: str) -> list[dict]:
    """``module.parameter_groups()`` as AdamW groups named ``<prefix>.<group>``."""
    if module is None:
        return []
    return [{"name": f"{prefix}.{group['name']}", "params": list(group["params"])}
            for group in module.parameter_groups()]


class RunState:
    """z [1, K] float32 (a leaf on ``device``), the fields, and the optimiser over all of them.

    ``background`` is None when the objective supplies its own background (reconstruction).
    """

    def __init__(self, bounds: tuple[torch.Tensor, torch.Tensor], field: torch.nn.Module,
                 background: torch.nn.Module | None, optim: OptimConfig, device: torch.device) -> None:
        self.lower = bounds[0].to(device=device, dtype=torch.float32)
        self.upper = bounds[1].to(device=device, dtype=torch.float32)
        self.clip_box = bool(optim.clip_box)
        self.z = torch.nn.Parameter(z_init(self.lower, self.upper, clip=self.clip_box).unsqueeze(0))
        self.field = field.to(device)
        self.background = background.to(device) if background is not None else None
        groups = [{"name": "coefficients", "params": [self.z], "lr": optim.lr_coefficients}]
        for group in _field_groups(self.field, "field") + _field_groups(self.background, "background"):
            group["lr"] = _group_lr(group["name"], optim)
            groups.append(group)
        self.optimizer = torch.optim.AdamW(groups, betas=tuple(optim.betas), eps=optim.eps,
                                           weight_decay=optim.weight_decay,
                                           fused=device.type in ("cpu", "cuda"))

    def coefficients(self) -> torch.Tensor:
        """[1, K] bounded coefficients σ(z), differentiable w.r.t. z."""
        return box_activation(self.z, self.lower, self.upper, clip=self.clip_box)

    def parameters(self) -> Iterator[torch.nn.Parameter]:
        for group in self.optimizer.param_groups:
            yield from group["params"]

    def zero_grad(self) -> None:
        self.optimizer.zero_grad(set_to_none=True)

    def finite(self, loss: torch.Tensor) -> torch.Tensor:
        """0-dim bool tensor: the loss and every gradient entry are finite (a sum is finite only if
        all its terms are). Stays on the device: reading it would wait for the GPU."""
        # the loss may live on the diffusion model's device: moved (device to device, no host sync)
        sums = [loss.detach().float().reshape(()).to(self.z.device)]
        known = self._known_finiteness()
        for p in self.parameters():
            if p.grad is None:
                continue
            sums.append(p.grad.sum().float() if p not in known else
                        torch.tensor(0.0 if known[p] else float("nan"), device=self.z.device))
        return torch.isfinite(torch.stack(sums)).all()

    def _known_finiteness(self) -> dict[torch.nn.Parameter, bool]:
        """What the fields' modules know about their gradients without reading them
        (``gradient_finiteness()``, e.g. the hash grid's CPU backward checks its table's on the way)."""
        known: dict[torch.nn.Parameter, bool] = {}
        for field in (self.field, self.background):
            for module in field.modules() if field is not None else ():
                report = getattr(module, "gradient_finiteness", None)
                if callable(report):
                    known.update(report())
        return known

    def step_if_finite(self, loss: torch.Tensor) -> torch.Tensor:
        """Apply one AdamW update unless the loss or a gradient is non-finite; drop the gradients.

        Returns the 0-dim bool finiteness flag. The fused AdamW (CPU and CUDA) takes the flag as
        ``found_inf`` — the mechanism ``torch.amp.GradScaler`` uses — and skips the update, the
        moments and the step count where it is set, so no host sync decides the branch. Other
        devices (no fused kernel) read the flag on the host.
        """
        finite = self.finite(loss)
        if self.optimizer.defaults.get("fused"):
            self.optimizer.found_inf = (~finite).to(torch.float32)
            try:
                self.optimizer.step()
            finally:
                del self.optimizer.found_inf
        elif bool(finite):
            self.optimizer.step()
        self.zero_grad()
        return finite

    def group_learning_rates(self) -> dict[str, float]:
        return {g["name"]: g["lr"] for g in self.optimizer.param_groups}

    def state_dict(self) -> dict:
        return {"z": self.z.detach().clone(), "field": self.field.state_dict(),
                "background": self.background.state_dict() if self.background is not None else {},
                "optimizer": self.optimizer.state_dict()}

    def load_state_dict(self, state: dict) -> None:
        with torch.no_grad():
            self.z.copy_(state["z"].to(self.z.device))
        self.field.load_state_dict(state["field"])
        if self.background is not None:
            self.background.load_state_dict(state["background"])
        self.optimizer.load_state_dict(state["optimizer"])

