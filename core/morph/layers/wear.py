"""What a body may wear at once (``geometry.wear``), and the outfit ``auto`` picks from a prompt's words.

Slots: an asset of kind ``clothes`` is ``shoes`` (tag ``Shoes``), a ``hat`` (tag ``Hats``) or else a
``suit``; ``hair``, ``eyebrows``, ``eyelashes``, ``teeth`` and ``tongue`` are slots of their own
kind. A body wears at most one asset per slot (MakeHuman's own rule for these kinds: its library
replaces the suit, the shoes, the hair… of a human when another is chosen), and teeth and tongue
only where the prior has a mouth (a ``mouth_cavity`` vertex group). Proxy topologies
(``proxymeshes``) are whole bodies of their own, not layers to wear.

``auto`` (:func:`choose_outfit`) reads the prompt's words against each asset's tags and name with
the table :data:`AUTO_WORDS` (documented in docs/guides/assets.md): always one suit, one pair of
shoes, eyebrows and eyelashes; a hat, hair, teeth and tongue when the prompt asks for them.
Deterministic: ties go to the catalogue's order.
"""

from __future__ import annotations

import re
from typing import Sequence

from ..errors import ConfigError
from ..hints import did_you_mean
from .catalogue import Asset, AssetCatalogue

__all__ = ["SLOTS", "AUTO_WORDS", "asset_slot", "outfit_assets", "choose_outfit", "AUTO"]

#: the value of ``geometry.wear`` that picks an outfit from the prompt
AUTO = "auto"
#: the slots, in the order a dressed body lists its layers when ``auto`` picks them
SLOTS = ("suit", "shoes", "hat", "hair", "eyebrows", "eyelashes", "teeth", "tongue")
#: slots that need a mouth
_MOUTH_SLOTS = ("teeth", "tongue")
#: the group a prior's mouth is (MakeHuman's ``helper-tongue``/mouth cavity; morph's body prior names it so)
MOUTH_GROUP = "mouth_cavity"

#: ``auto``'s table: a word of the prompt -> what it asks for, (slot, the tag or name part) pairs. Tags are
#: MakeHuman's (``Female``, ``Male``, ``Elegant``, ``Sport``, ``Casual``, ``Long``, ``Short``, ``Bob``,
#: ``Afro``, ``Hats``); "name:" matches a part of the asset's name. "gender" words steer the suit
#: and the hair; a suit word steers the suit's style.
_TABLE: list[tuple[str, str, str]] = [  # (words, slot, tag or "name:" part)
    ("woman women female girl lady queen princess mother grandmother wife bride sister actress she her "
     "businesswoman sportswoman policewoman chairwoman saleswoman fisherwoman", "gender", "female"),
    ("man men male boy guy gentleman king prince father grandfather husband groom brother actor he his "
     "businessman sportsman policeman chairman salesman fisherman fireman postman craftsman", "gender", "male"),
    ("suit elegant wedding business businessman businesswoman formal tuxedo gala banker lawyer executive bride groom",
     "suit", "elegant"),
    ("sport sports sporty soccer football footballer runner running athlete athletic jogger tennis gym basketball",
     "suit", "sport"),
    ("worker work mechanic builder construction janitor plumber", "suit", "name:worksuit"),
    ("casual jeans tshirt hoodie", "suit", "casual"),
    ("hat fedora detective gangster", "hat", "hats"),
    ("long longhaired", "hair", "long"),
    ("short shorthaired", "hair", "short"),
    ("ponytail", "hair", "name:ponytail"),
    ("braid braids braided", "hair", "name:braid"),
    ("bob", "hair", "bob"),
    ("afro", "hair", "afro"),
    ("hair haired hairstyle", "hair", ""),
    ("bald shaved hairless", "bald", ""),
    ("smile smiling grin grinning laugh laughing teeth", "teeth", ""),
]
AUTO_WORDS: dict[str, tuple[tuple[str, str], ...]] = {}
for _words, _slot, _wanted in _TABLE:
    for _word in _words.split():
        AUTO_WORDS[_word] = AUTO_WORDS.get(_word, ()) + ((_slot, _wanted),)


#: words after which a hair word describes no hair style
_FACIAL_HAIR = {"beard", "beards", "moustache", "mustache", "goatee", "sideburns"}


def asset_slot(asset: Asset) -> str | None:
    """The slot an asset fills (module doc), or None for a proxy topology."""
    if asset.kind == "clothes":
        tags = {tag.lower() for tag in asset.tags}
        return "shoes" if "shoes" in tags else "hat" if "hats" in tags else "suit"
    return asset.kind if asset.kind in SLOTS else None


def _by_name(catalogue: AssetCatalogue, assets: Sequence[Asset], name: str) -> Asset:
    for asset in assets:
        if asset.name == name:
            return asset
    hint = did_you_mean(name, [asset.name for asset in assets])
    raise ConfigError(f"geometry.wear names {name!r}, which catalogue {catalogue.name!r} does not hold{hint}; "
                      f"`morph assets list` shows every asset, or use geometry.wear=auto")


def outfit_assets(names: Sequence[str], catalogue: AssetCatalogue, has_mouth: bool,
                  assets: Sequence[Asset] | None = None) -> list[Asset]:
    """The assets ``names`` asks for, checked against the wear rules (module doc); ``ConfigError`` names the fix.

    ``assets``: the catalogue's assets when the caller already listed them.
    """
    assets = list(catalogue.assets() if assets is None else assets)
    chosen: list[Asset] = []
    filled: dict[str, str] = {}
    for name in names:
        asset = _by_name(catalogue, assets, name)
        if asset.binding is None:
            raise ConfigError(f"geometry.wear names {name!r}, whose files are not on this machine: "
                              f"{catalogue.name}: {catalogue.status()}")
        slot = asset_slot(asset)
        if slot is None:
            raise ConfigError(f"{name!r} is a {asset.kind} asset (a body topology of its own), not a layer to wear; "
                              f"take it out of geometry.wear")
        if slot in _MOUTH_SLOTS and not has_mouth:
            raise ConfigError(f"{name!r} is {slot}, which only a prior with a mouth (a {MOUTH_GROUP!r} vertex group) "
                              f"can wear; take it out of geometry.wear")
        if slot in filled:
            raise ConfigError(f"geometry.wear has two {slot} layers, {filled[slot]!r} and {name!r}; a body wears at "
                              f"most one of each ({', '.join(SLOTS)}): keep one")
        filled[slot] = name
        chosen.append(asset)
    return chosen


def _words(prompt: str) -> list[str]:
    return re.findall(r"[a-z]+", prompt.lower())


def _matches(asset: Asset, wanted: str) -> bool:
    if wanted.startswith("name:"):
        return wanted[len("name:"):] in asset.name.lower()
    return wanted in {tag.lower() for tag in asset.tags}


def _best(candidates: Sequence[Asset], wants: Sequence[str], gender: str | None) -> Asset | None:
    """The candidate matching most of ``wants`` (3 each) and the gender (2; the other gender's tag −2)."""
    best, best_score = None, None
    other = {"female": "male", "male": "female"}.get(gender or "")
    for asset in candidates:  # catalogue order: the first of equal scores wins
        tags = {tag.lower() for tag in asset.tags}
        score = 3 * sum(_matches(asset, want) for want in wants)
        score += 2 * (gender in tags) - 2 * (other in tags) if gender else 0
        if best_score is None or score > best_score:
            best, best_score = asset, score
    return best


def choose_outfit(prompt: str, assets: Sequence[Asset], has_mouth: bool) -> list[str]:
    """``auto``: asset names for ``prompt`` (module doc; :data:`AUTO_WORDS`), in :data:`SLOTS` order.

    ``assets``: a catalogue's assets with their tags (those on disk; others are skipped).
    """
    words = _words(prompt)
    asked: dict[str, list[str]] = {}
    for position, word in enumerate(words):
        for slot, wanted in AUTO_WORDS.get(word, ()):
            if slot == "hair" and wanted in ("long", "short") and "hair" not in words[position + 1:position + 3] \
                    and not word.endswith("haired"):
                continue  # "long" and "short" ask for hair only as "long hair", "short blond hair"
            if slot == "hair" and set(words[position + 1:position + 2]) & _FACIAL_HAIR:
                continue  # "a braided beard" asks for no hair style
            asked.setdefault(slot, []).append(wanted)
    genders = asked.get("gender", [])
    gender = genders[0] if genders else None
    by_slot: dict[str, list[Asset]] = {}
    for asset in assets:
        slot = asset_slot(asset)
        if slot is not None and asset.binding is not None:
            by_slot.setdefault(slot, []).append(asset)
    picks: dict[str, Asset | None] = {
        "suit": _best(by_slot.get("suit", []), [w for w in asked.get("suit", []) if w], gender),
        "shoes": _best(by_slot.get("shoes", []), [], None),
        "eyebrows": _best(by_slot.get("eyebrows", []), [], None),
        "eyelashes": _best(by_slot.get("eyelashes", []), [], None),
    }
    if "hat" in asked:
        picks["hat"] = _best(by_slot.get("hat", []), [w for w in asked["hat"] if w != "hats"] or [], None)
    if "hair" in asked and "bald" not in asked:
        picks["hair"] = _best(by_slot.get("hair", []), [w for w in asked["hair"] if w], gender)
    if "teeth" in asked and has_mouth:
        picks["teeth"] = _best(by_slot.get("teeth", []), [], None)
        picks["tongue"] = _best(by_slot.get("tongue", []), [], None)
    return [picks[slot].name for slot in SLOTS if picks.get(slot) is not None]
