"""A prompt is tokenised once: the count for the run's note and the ids the encoder reads come from one call."""

from __future__ import annotations

from types import SimpleNamespace

import torch

from morph.run.prompts import PromptConditioning

LONG = "a very detailed old sea captain with a grey beard " * 10  # well over CLIP's 77 tokens


class _CountingTokenizer:
    """The prior's own tokenizer, counting the texts it tokenises (``pad`` does not tokenise)."""

    def __init__(self, tokenizer):
        self.tokenizer, self.texts = tokenizer, 0

    def __call__(self, texts, *args, **kwargs):
        self.texts += len(texts) if isinstance(texts, list) else 1
        return self.tokenizer(texts, *args, **kwargs)

    def __getattr__(self, name):
        return getattr(self.tokenizer, name)


def _sds(view_dependent: str) -> SimpleNamespace:
    return SimpleNamespace(view_dependent_prompting=view_dependent, front_threshold=45.0, back_threshold=45.0,
                           overhead_threshold=60.0)


def test_a_cut_prompt_reads_as_the_tokenizers_own_truncation_and_counts_its_full_length(sd15_prior):
    tokenizer = sd15_prior.tokenizer
    embedding = sd15_prior.encode_prompt(LONG, "blurry")
    full = len(tokenizer(LONG, verbose=False).input_ids)
    assert full > 77 and embedding.token_counts == (full, len(tokenizer("blurry", verbose=False).input_ids))
    assert embedding.token_limit == 77
    ids = tokenizer([LONG, "blurry"], padding="max_length", max_length=77, truncation=True,
                    return_tensors="pt").input_ids
    with torch.no_grad():
        expected = sd15_prior.text_encoder(ids)[0]
    torch.testing.assert_close(torch.cat([embedding.cond, embedding.uncond]), expected)


def test_the_run_tokenises_each_text_once_and_notes_the_cut_ones(sd15_prior, monkeypatch):
    counting = _CountingTokenizer(sd15_prior.tokenizer)
    monkeypatch.setattr(sd15_prior, "tokenizer", counting)
    conditioning = PromptConditioning(sd15_prior, LONG, "blurry", _sds("true"))  # sd15: one view a step
    # the prompt, its 4 view prompts and the negative prompt once, in one batch: 6 texts, none again for the notes
    assert counting.texts == 1 + 4 + 1
    notes = conditioning.too_long()
    assert len(notes) == 1 and notes[0].startswith("the prompt sent is ") and "reads only the first 77" in notes[0]


def test_a_batch_of_prompts_encodes_as_each_prompt_alone(sd15_prior):
    texts = ["a knight", "a knight, front view", LONG]
    batch = sd15_prior.encode_prompts(texts, "blurry")
    for text, embedding in zip(texts, batch):
        alone = sd15_prior.encode_prompt(text, "blurry")
        torch.testing.assert_close(embedding.cond, alone.cond)
        torch.testing.assert_close(embedding.uncond, alone.uncond)
        assert embedding.token_counts == alone.token_counts and embedding.prompt == text


def test_a_view_prompt_pushed_past_the_limit_is_named(sd15_prior):
    tokenizer = sd15_prior.tokenizer
    words = ["captain"]
    while len(tokenizer(" ".join([*words, "a"]), verbose=False).input_ids) <= 77:
        words.append("a")
    prompt = " ".join(words)  # fits just; ", side view" and the other suffixes do not
    assert len(tokenizer(prompt, verbose=False).input_ids) <= 77
    notes = PromptConditioning(sd15_prior, prompt, "", _sds("true")).too_long()
    assert notes and all("-view prompt is" in note and "is cut: shorten --prompt" in note for note in notes)
