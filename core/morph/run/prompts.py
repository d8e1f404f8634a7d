"""The text a run sends to the diffusion prior: the templated prompt, and one per view direction.

* **Template** (``run.prompt_template``): a format string with ``{prompt}``; empty means the
  geometric prior's own (the body prior's ``"{prompt}, shaved head, wearing a tank top"``, thesis
  §5.2), ``"{prompt}"`` sends the prompt as typed.
* **View-dependent prompts** (threestudio's prompt processor, its suffix form): a single-view
  prior sees one render at a time and is told from where: ``"<prompt>, front view"`` when the
  camera's azimuth lies within ``sds.front_threshold`` degrees of the prior's front (morph
  azimuth 0), ``", back view"`` within ``sds.back_threshold`` of the back, ``", side view"``
  otherwise, and ``", overhead view"`` above ``sds.overhead_threshold`` degrees of elevation
  (which wins over the others). The negative prompt is the same for every view. Each direction's
  text is encoded once, when the run starts (in one batch, the negative prompt once, where the
  prior offers ``encode_prompts``: ``morph.protocols.EncodesPromptBatch``). ``sds.view_dependent_prompting=auto`` turns this on
  for single-view priors (``sd15``, ``lora``) and off for multi-view priors (``mvdream``, whose
  camera input already says where each view is, as MVDream-threestudio has it).
"""

from __future__ import annotations

import torch

from ..errors import ConfigError
from ..protocols import EncodesPromptBatch
from ..types import Cameras, PromptEmbedding

__all__ = ["DIRECTIONS", "templated_prompt", "view_prompt", "view_direction_index", "wants_view_prompts",
           "PromptConditioning"]

#: view directions in the order of threestudio's prompt processor (side is the fallback)
DIRECTIONS = ("side", "front", "back", "overhead")
_SWITCHES = {"auto": None, "true": True, "on": True, "yes": True, "false": False, "off": False, "no": False}


def templated_prompt(template: str, prompt: str, key: str = "the prior's prompt_template") -> str:
    """``template`` (``"{prompt}, wearing a tank top"``) filled with ``prompt``; ConfigError names ``key``."""
    if "{prompt}" not in template:
        raise ConfigError(f"{key}={template!r} has no {{prompt}} in it, so the prompt would be dropped; "
                          f"write e.g. '{{prompt}}, studio lighting' ('{{prompt}}' alone sends the prompt as typed)")
    try:
        return template.format(prompt=prompt)
    except (KeyError, IndexError, ValueError) as exc:
        raise ConfigError(f"{key}={template!r} is not a format string with only {{prompt}} in it ({exc}); "
                          f"double literal braces as {{{{ and }}}}") from exc


def view_prompt(prompt: str, direction: str) -> str:
    """``"<prompt>, <direction> view"`` (threestudio's suffixes)."""
    if direction not in DIRECTIONS:
        raise ConfigError(f"view direction {direction!r} is not one of {', '.join(DIRECTIONS)}")
    return f"{prompt}, {direction} view"


def view_direction_index(azimuth_deg: torch.Tensor, elevation_deg: torch.Tensor, front_threshold: float,
                         back_threshold: float, overhead_threshold: float) -> torch.Tensor:
    """[V] int64 index into ``DIRECTIONS`` per view, on the cameras' device (no host sync).

    Azimuth in morph degrees (0 = the prior's front), wrapped to [−180, 180); elevation in degrees.
    """
    azimuth = torch.remainder(azimuth_deg + 180.0, 360.0) - 180.0
    index = torch.zeros_like(azimuth, dtype=torch.int64)
    index = torch.where(azimuth.abs() < front_threshold, 1, index)
    index = torch.where(azimuth.abs() > 180.0 - back_threshold, 2, index)
    return torch.where(elevation_deg > overhead_threshold, 3, index)


def wants_view_prompts(setting, num_views: int) -> bool:
    """``sds.view_dependent_prompting`` (auto | true | false) for a prior scoring ``num_views`` views at once."""
    key = str(setting).strip().lower()
    if key not in _SWITCHES:
        raise ConfigError(f"sds.view_dependent_prompting={setting!r} is not one of auto, true, false")
    choice = _SWITCHES[key]
    return int(num_views) == 1 if choice is None else choice


class PromptConditioning:
    """The run's text conditioning, encoded once: one embedding, or one per view direction.

    Args:
        diffusion: a DiffusionPrior (``encode_prompt``, ``num_views``).
        prompt: the templated prompt; negative_prompt: the unconditional slot's text.
        sds_config: ``SDSConfig`` (view-dependent switch and thresholds).
    """

    def __init__(self, diffusion, prompt: str, negative_prompt: str, sds_config) -> None:
        self.prompt, self.negative_prompt = prompt, negative_prompt
        self.view_dependent = wants_view_prompts(sds_config.view_dependent_prompting, int(diffusion.num_views))
        self.thresholds = (float(sds_config.front_threshold), float(sds_config.back_threshold),
                           float(sds_config.overhead_threshold))
        self.view_prompts: dict[str, str] = {}
        if self.view_dependent:
            self.view_prompts = {direction: view_prompt(prompt, direction) for direction in DIRECTIONS}
        texts = [prompt, *self.view_prompts.values()]
        if isinstance(diffusion, EncodesPromptBatch):  # one batch: the negative prompt encoded once
            embeddings = diffusion.encode_prompts(texts, negative_prompt)
        else:
            embeddings = [diffusion.encode_prompt(text, negative_prompt) for text in texts]
        self.embedding = embeddings[0]
        encoded: dict[str, PromptEmbedding] = dict(zip(self.view_prompts, embeddings[1:]))
        if self.view_dependent:
            self._table = torch.cat([embedding.cond for embedding in encoded.values()])  # [4, L, D]
        self._too_long = _too_long(diffusion, self.embedding, encoded)  # each text was tokenised once, above

    def too_long(self) -> list[str]:
        """One line per text the prior's text encoder reads only in part (empty when all fit)."""
        return list(self._too_long)

    def embedding_for(self, cameras: Cameras) -> PromptEmbedding:
        """The embedding for a step's V views: cond [V, L, D] by direction, or the one [1, L, D]."""
        if not self.view_dependent:
            return self.embedding
        index = view_direction_index(cameras.azimuth_deg, cameras.elevation_deg, *self.thresholds)
        cond = self._table.index_select(0, index.to(self._table.device))
        return PromptEmbedding(cond=cond, uncond=self.embedding.uncond, prompt=self.prompt,
                               negative_prompt=self.negative_prompt)

    def sent(self) -> dict:
        """What reaches the text encoder, for the console and ``run.json``."""
        document = {"prompt_sent": self.prompt, "negative_prompt_sent": self.negative_prompt}
        if self.view_dependent:
            document["view_prompts_sent"] = dict(self.view_prompts)
        return document


def _too_long(diffusion, embedding: PromptEmbedding, view_embeddings: dict[str, PromptEmbedding]) -> list[str]:
    """Lines naming each text longer than the text encoder reads, from the counts of its one tokenisation.

    Needs a prior whose embeddings carry ``token_counts`` (the capability ``CountsPromptTokens``);
    a view prompt is named only when the prompt itself fits (otherwise every view prompt is cut as well).
    """
    if embedding.token_counts is None or embedding.token_limit is None:
        return []
    encoder = getattr(diffusion, "text_encoder_name", "the text encoder")
    limit = embedding.token_limit
    texts = [("the prompt sent", embedding.token_counts[0], "shorten --prompt (or run.prompt_template)"),
             ("the negative prompt", embedding.token_counts[1], "shorten it with sds.negative_prompt='…'")]
    lines = [f"{which} is {tokens} tokens long; {encoder} reads only the first {limit}, so the rest of it is "
             f"ignored: {fix}" for which, tokens, fix in texts if tokens > limit]
    if embedding.token_counts[0] <= limit:
        for direction, view in view_embeddings.items():
            tokens = view.token_counts[0] if view.token_counts else 0
            if tokens > limit:
                lines.append(f"the {direction}-view prompt is {tokens} tokens long; {encoder} reads only the first "
                             f"{limit}, so its end (', {direction} view') is cut: shorten --prompt")
    return lines
