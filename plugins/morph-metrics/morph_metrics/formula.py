"""The MV-CLIP formula (thesis §5.2, eqs. 5.3–5.5) on plain numpy embeddings.

    ē = mean_v e_v            (e_v: *unnormalised* projected image embedding of view v)
    MV-CLIP = σ · ⟨ē/‖ē‖, u/‖u‖⟩   (u: projected text embedding, σ: the model's logit scale)

Averaging before normalising weights each view by its embedding norm; normalising first
would be a different metric, so the order matters and is tested.
"""

from __future__ import annotations

import numpy as np

__all__ = ["mv_clip"]


def mv_clip(image_embeds: np.ndarray, text_embed: np.ndarray, logit_scale: float) -> float:
    """MV-CLIP of one object.

    Args:
        image_embeds: [V, D] float, projected image embeddings of the V views, unnormalised.
        text_embed: [D] float, projected text embedding of the prompt.
        logit_scale: σ = exp(the checkpoint's logit_scale parameter), 100 for OpenAI CLIP.
    """
    image_embeds = np.asarray(image_embeds, dtype=np.float64)
    text_embed = np.asarray(text_embed, dtype=np.float64).reshape(-1)
    mean_embed = image_embeds.mean(axis=0)
    cosine = mean_embed @ text_embed / (np.linalg.norm(mean_embed) * np.linalg.norm(text_embed))
    return float(logit_scale * cosine)
