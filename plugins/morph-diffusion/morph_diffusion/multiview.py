"""MVDream's multi-view self-attention as a diffusers attention processor.

In every transformer block MVDream runs self-attention over the tokens of all views of one
object jointly: (b·f, l, c) -> (b, f·l, c), attend, and back; cross-attention and feed-forward
stay per view, and there are no new weights. Views of one object are contiguous in the batch
(with CFG each half, uncond then cond, stays grouped). diffusers does not save attention
processors, so :func:`attach_multiview_attention` runs after every load.
"""

from __future__ import annotations

import torch
from diffusers.models.attention_processor import AttnProcessor2_0

__all__ = ["MultiViewAttnProcessor", "attach_multiview_attention"]


class MultiViewAttnProcessor:
    """Self-attention across the ``num_views`` views of each object (SDPA underneath)."""

    def __init__(self, num_views: int = 4) -> None:
        self.num_views = num_views
        self._attention = AttnProcessor2_0()

    def __call__(self, attn, hidden_states: torch.Tensor, encoder_hidden_states: torch.Tensor | None = None,
                 attention_mask: torch.Tensor | None = None, temb: torch.Tensor | None = None,
                 *args, **kwargs) -> torch.Tensor:
        views_batch, tokens, channels = hidden_states.shape
        objects = views_batch // self.num_views
        joint = hidden_states.reshape(objects, self.num_views * tokens, channels)
        out = self._attention(attn, joint, encoder_hidden_states, attention_mask, temb)
        return out.reshape(views_batch, tokens, channels)


def attach_multiview_attention(unet, num_views: int = 4) -> None:
    """Put the multi-view processor on every self-attention (``attn1``) of a UNet2DConditionModel."""
    processors = {name: MultiViewAttnProcessor(num_views) if name.endswith("attn1.processor") else AttnProcessor2_0()
                  for name in unet.attn_processors}
    unet.set_attn_processor(processors)
