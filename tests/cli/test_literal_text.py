"""Prompts and text values are text: what reaches the text encoder is what the user typed.

Texts full of what omegaconf and YAML would act on (``${…}`` interpolations, ``{…}`` flow
mappings, ``[``, ``#``, ``: ``, quotes, backslashes, emoji) go in through ``--prompt``, a
``KEY=VALUE`` override, a ``--config`` file and every batch prompts format, and through the
written ``config.yaml`` and checkpoint on ``--resume``. A diffusion plugin registered for the
test (the weight-free fake prior, with its ``encode_prompt`` recording its arguments) shows
what the text encoder was given; the config system itself is the real one. Control characters
are refused with one line naming the code point and the character's position.
"""

from __future__ import annotations

import json
import random

import pytest
import yaml

from morph.registry import register_plugin, unregister_plugin
from morph.testing.fakes import FakeDiffusionPrior
from tests.cli.helpers import folder_hash, morph, one_line

_FRAGMENTS = ["${oc.env:HOME}", "${run.seed}", "${x}", "{prompt}", "{prompt}, studio lighting", "[", "]", "{",
              "}", "#", " # ", ": ", "key: value", "- ", "&anchor", "*alias", "!!python/object", "%", "@", "`",
              "'", '"', "\\", "\\${x}", "🦊", "狐", "null", "1e3", "=", ",", "a", "knight", " "]

#: fixed cases, then random compositions (seeded: the same on every run)
TEXTS = ["${oc.env:HOME}", "${run.seed}", "${x}", "{prompt}, studio lighting", "a [b", "c ] d {", "a # b",
         "ugly: bad", "key: value, x: y", "- a list?", "it's 'quoted' here", "\\${x} back\\slash", "🦊 fox 狐",
         "null", "1e3", "a \"double\" quote"]
_random = random.Random(26)
TEXTS += ["".join(_random.choice(_FRAGMENTS) for _ in range(6)).strip() or "x" for _ in range(6)]
TEXTS = [t for t in TEXTS if not t.startswith("#") and not (t[0] == t[-1] and t[0] in "'\"")]

TINY = ["--geom", "tiny", "--diffusion", "recording", "-n", "2", "--device", "cpu", "diffusion.num_views=4",
        "schedule.low_resolution=32", "schedule.high_resolution=32", "appearance.log2_table_size=12",
        "run.texture_resolution=32", "run.turntable_resolution=32", "run.preview_every=0",
        "run.checkpoint_every=1", "run.prompt_template={prompt}"]  # the README's example, as typed in bash


class RecordingDiffusion(FakeDiffusionPrior):
    """The fake prior, remembering every (prompt, negative prompt) its text encoder was given."""

    name = "recording"
    encoded: list[tuple[str, str]] = []

    def encode_prompt(self, prompt: str, negative_prompt: str = ""):
        RecordingDiffusion.encoded.append((prompt, negative_prompt))
        return super().encode_prompt(prompt, negative_prompt)


@pytest.fixture(autouse=True)
def recording(tiny_plugins):
    register_plugin("diffusion", RecordingDiffusion)
    RecordingDiffusion.encoded = []
    yield RecordingDiffusion.encoded
    unregister_plugin("diffusion", RecordingDiffusion.name)


@pytest.mark.parametrize("text", TEXTS)
def test_a_text_reaches_the_encoder_as_typed_from_every_source(monkeypatch, capsys, tmp_path, recording, text):
    folder = tmp_path / "cli"
    assert morph(monkeypatch, "run", *TINY, "-p", text, f"sds.negative_prompt={text}", "run.keep_checkpoint=true",
                 "-o", folder) == 0, capsys.readouterr().err
    assert set(recording) == {(text, text)}
    manifest = json.loads((folder / "run.json").read_text())
    assert manifest["provenance"]["prompt_sent"] == text and manifest["provenance"]["negative_prompt_sent"] == text

    recording.clear()  # the written config.yaml and checkpoint, read back by --resume
    assert morph(monkeypatch, "run", "--resume", "-o", folder, "-n", "3") == 0, capsys.readouterr().err
    assert set(recording) == {(text, text)}

    recording.clear()  # a KEY=VALUE override and a --config file
    config = tmp_path / "morph.yaml"
    config.write_text(yaml.safe_dump({"sds": {"negative_prompt": text}}, allow_unicode=True), encoding="utf-8")
    assert morph(monkeypatch, "run", *TINY, f"run.prompt={text}", "-c", config, "-o", tmp_path / "file") == 0
    assert set(recording) == {(text, text)}


@pytest.mark.slow
def test_batch_files_of_every_format_pass_prompts_and_cells_literally(monkeypatch, capsys, tmp_path, recording):
    settings = [arg for arg in TINY if "=" in arg]
    (tmp_path / "p.txt").write_text("\n".join(TEXTS) + "\n", encoding="utf-8")
    (tmp_path / "p.jsonl").write_text("".join(json.dumps({"prompt": t, "sds": {"negative_prompt": t}}) + "\n"
                                              for t in TEXTS), encoding="utf-8")
    import csv

    with open(tmp_path / "p.csv", "w", newline="", encoding="utf-8") as handle:
        writer = csv.writer(handle)
        writer.writerow(["prompt", "sds.negative_prompt"])
        writer.writerows([t, t] for t in TEXTS)
    for name, negative in (("p.txt", False), ("p.jsonl", True), ("p.csv", True)):
        recording.clear()
        args = ["batch", tmp_path / name, "-o", tmp_path / f"out-{name}", "--geom", "tiny", "--diffusion",
                "recording", "optim.iterations=1", "run.device=cpu", *settings, *([] if negative else ["sds.negative_prompt="])]
        assert morph(monkeypatch, *args) == 0, capsys.readouterr()
        assert sorted(set(recording)) == sorted((t, t if negative else "") for t in TEXTS), name


_CONTROLS = [("\x01", "U+0001 (SOH)"), ("\x1b", "U+001B (ESC)"), ("\x07", "U+0007 (BEL)"),
             ("\x7f", "U+007F (DEL)"), ("\x9b", "U+009B (a C1 control)")]
_RULE = "; remove it (text may hold tabs and newlines, no other control characters)"


@pytest.mark.parametrize("char, named", _CONTROLS)
def test_control_characters_are_refused_naming_the_character_and_where(monkeypatch, capsys, tmp_path, char,
                                                                       named):
    (tmp_path / "mine.txt").write_text("keep")
    before = folder_hash(tmp_path)
    cases = [
        (["run", *TINY, "-p", f"ab{char}c", "-o", tmp_path / "a"],
         f"error: --prompt holds the control character {named} at character 3{_RULE}"),
        (["run", *TINY, "-p", "x", f"sds.negative_prompt={char}", "-o", tmp_path / "a"],
         f"error: command-line overrides: sds.negative_prompt holds the control character {named} at character 1"
         f"{_RULE}"),
    ]
    config = tmp_path / "c.yaml"
    config.write_text(yaml.safe_dump({"run": {"prompt": f"a{char}"}}))
    cases.append((["run", *TINY, "-c", config, "-o", tmp_path / "a"],
                  f"error: config file {config}: run.prompt holds the control character {named} at character 2"
                  f"{_RULE}"))
    raw = tmp_path / "raw.yaml"  # the character itself in the file, which YAML refuses
    raw.write_text(f"run:\n  prompt: a{char}b\n", encoding="utf-8")
    cases.append((["run", *TINY, "-c", raw, "-o", tmp_path / "a"],
                  f"error: config file {raw} holds the control character {named} at line 2, column 12{_RULE}"))
    prompts = tmp_path / "p.txt"
    prompts.write_text(f"a fine prompt\nbad {char} one\n", encoding="utf-8")
    cases.append((["batch", prompts, "-o", tmp_path / "batch", "--geom", "tiny", "--diffusion", "recording"],
                  f"error: {prompts}:2: the prompt holds the control character {named} at character 5{_RULE}"))
    for args, message in cases:
        assert morph(monkeypatch, *args) == 1
        assert one_line(capsys.readouterr().err) == message
        config_and_prompts = {"c.yaml", "raw.yaml", "p.txt"}
        assert {k: v for k, v in folder_hash(tmp_path).items() if k not in config_and_prompts} == before
        assert not (tmp_path / "a").exists() and not (tmp_path / "batch").exists()  # no folder, no lone lock


def test_tabs_and_newlines_are_text(monkeypatch, capsys, tmp_path, recording):
    text = "a knight\tin armour\non a horse"
    assert morph(monkeypatch, "run", *TINY, "-p", text, "-o", tmp_path / "run") == 0
    assert {prompt for prompt, _ in recording} == {text}


#: Documented examples (docs/) that pass a text value, as bash hands them over (shlex), and what the key must hold
_README_EXAMPLES = [("run.prompt_template='{prompt}'", "run.prompt_template", "{prompt}"),
                    ("'run.prompt_template={prompt}, studio lighting'", "run.prompt_template",
                     "{prompt}, studio lighting"),
                    ("'sds.negative_prompt=ugly: bad'", "sds.negative_prompt", "ugly: bad"),
                    ("sds.negative_prompt=''", "sds.negative_prompt", ""),
                    ("run.deterministic=on", "run.deterministic", "on"),
                    ("-p '${oc.env:HOME}'", "run.prompt", "${oc.env:HOME}"),
                    ("\"run.prompt='a b'\"", "run.prompt", "a b")]


@pytest.mark.parametrize("typed, key, expected", _README_EXAMPLES)
def test_documented_examples_work_as_typed_in_bash(monkeypatch, capsys, typed, key, expected):
    import shlex
    from pathlib import Path

    from omegaconf import OmegaConf

    from morph.config.text import read_yaml_literal

    docs = Path(__file__).parents[2] / "docs"
    pages = "\n".join(page.read_text(encoding="utf-8") for page in sorted(docs.rglob("*.md")))
    assert typed.replace("-p ", "") in pages.replace("\n  ", " ")
    assert morph(monkeypatch, "run", "--print-config", "--geom", "tiny", "--diffusion", "fake",
                 *shlex.split(typed)) == 0
    printed = read_yaml_literal(capsys.readouterr().out, "--print-config")
    assert OmegaConf.select(printed, key) == expected
