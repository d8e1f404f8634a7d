"""MakeHuman's assets as a user gets them: the pinned file table, the ``makehuman`` catalogue through the
hook, ``morph assets list|fetch``, and the check that the fitter reproduces MakeHuman's own ``.obj`` files.

The real files come from ``$MORPH_MAKEHUMAN_ASSETS`` (CI unpacks ``../shared``'s archive there); tests that
need them skip with the reason when it is unset.
"""

from __future__ import annotations

import os
import re
from collections import Counter
from pathlib import Path

import pytest

from morph_body.makehuman_assets import COMMIT, ENV_VAR, FILES, binding_paths, fetch_assets, list_assets
from morph_cli.testing import morph, one_line

#: the assets whose reference distances the raw base mesh meets (all three axis scales 1)
ON_THE_BASE_MESH = {"fedora", "fedora_cocked", "eyelashes02", "eyelashes03", "eyelashes04", "short04", "tongue01"}


@pytest.fixture
def assets_folder() -> Path:
    value = os.environ.get(ENV_VAR)
    if not value:
        pytest.skip(f"${ENV_VAR} is unset: unpack ../shared/data/makehuman-assets/makehuman-assets.tar.xz and point "
                    f"it at the folder (CI does)")
    from morph_body.makehuman_assets import locate_assets

    return locate_assets()


def test_the_pinned_table_names_every_file_once_with_its_digest():
    paths = [item.path for item in FILES]
    assert len(paths) == len(set(paths)) == 187 and len(COMMIT) == 40
    assert all(re.fullmatch(r"[0-9a-f]{64}", item.sha256) and item.size > 0 for item in FILES)
    bindings = binding_paths()
    assert len(bindings) == 60
    for binding in bindings:  # each binding's mesh comes with it
        assert str(Path(binding).with_suffix(".obj")) in paths or Path(binding).stem.startswith("fedora")


def test_the_catalogue_comes_through_the_hook():
    from morph.layers import asset_catalogues, find_catalogue

    assert "makehuman" in [catalogue.name for catalogue in asset_catalogues()]
    catalogue = find_catalogue("makehuman")
    assert catalogue.plugin == "body" and catalogue.licence == "CC0-1.0" and COMMIT in catalogue.source
    with pytest.raises(Exception, match="did you mean 'makehuman'"):
        find_catalogue("makehumans")


def test_the_recorded_digests_are_those_of_the_shared_copy(assets_folder):
    from morph.layers import verify_pinned_files

    assert verify_pinned_files(assets_folder, FILES, digests=True) == []


def test_list_reads_counts_tags_and_helper_bindings_from_the_files(assets_folder):
    assets = {asset.name: asset for asset in list_assets()}
    assert Counter(asset.kind for asset in assets.values()) == {
        "clothes": 20, "hair": 10, "eyebrows": 12, "eyelashes": 4, "teeth": 6, "tongue": 1, "proxymeshes": 7}
    suit = assets["female_casualsuit01"]
    assert (suit.vertices, suit.faces, suit.tags, suit.licence) == (2197, 2118, ("Female", "Casual"), "CC0-1.0")
    assert suit.helper_vertices == 2197 and suit.hidden_vertices == 5372
    assert assets["male_worksuit01"].helper_vertices == 0  # the one suit bound to the skin
    assert assets["short01"].helper_vertices == 0 and assets["bob01"].helper_vertices == 5203
    assert assets["proxy741"].vertices == 741


def test_list_without_the_files_names_the_assets_and_how_to_get_them(monkeypatch, capsys, tmp_path):
    monkeypatch.delenv(ENV_VAR, raising=False)
    monkeypatch.setenv("MORPH_CACHE_DIR", str(tmp_path))
    assert morph(monkeypatch, "assets", "list") == 0
    out = one_line(capsys.readouterr().out)
    assert "female_casualsuit01" in out and "not on this machine" in out and "morph assets fetch makehuman" in out


def test_fetch_offline_fails_in_one_line_naming_what_to_download_and_where(monkeypatch, capsys, tmp_path):
    monkeypatch.setenv("HF_HUB_OFFLINE", "1")
    monkeypatch.setenv("MORPH_CACHE_DIR", str(tmp_path))
    assert morph(monkeypatch, "assets", "fetch", "makehuman") == 1
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert err.startswith("error: cannot download MakeHuman assets") and "HF_HUB_OFFLINE=1" in err
    assert f"makehumancommunity/makehuman-assets at commit {COMMIT}" in err and f"${ENV_VAR}" in err
    assert not any(tmp_path.iterdir())  # nothing left behind


def test_fetch_checks_every_file_and_the_copy_is_then_found(assets_folder, monkeypatch, tmp_path):
    from morph.layers import verify_pinned_files

    monkeypatch.setenv("HF_HUB_OFFLINE", "0")
    monkeypatch.setenv("MORPH_CACHE_DIR", str(tmp_path / "cache"))
    folder = fetch_assets(url=assets_folder.as_uri(), progress=False)  # a mirror: the same files, each checked
    assert folder == tmp_path / "cache" / "makehuman" / COMMIT / "makehuman-assets"
    assert verify_pinned_files(folder, FILES, digests=True) == []
    monkeypatch.delenv(ENV_VAR)
    from morph_body.makehuman_assets import locate_assets

    assert locate_assets() == folder


def test_the_scale_one_assets_reproduce_their_obj_on_the_raw_base_mesh(assets_folder):
    """The issue's first check on the body the data allows without anny's model: the raw base mesh."""
    from morph_body.assets_check import TOLERANCE_MM, check_assets

    rows = {row.name: row for row in check_assets(assets_folder, with_anny=False)}
    assert len(rows) == 60
    reproduced = {name for name, row in rows.items() if row.reproduced}
    assert reproduced == ON_THE_BASE_MESH
    assert all(rows[name].max_mm < 0.05 < TOLERANCE_MM for name in ON_THE_BASE_MESH)  # 0.015 mm measured
    assert all(row.reason for row in rows.values() if not row.reproduced)
    assert "disagree" in rows["eyelashes01"].reason  # scales 1, yet 34 vertices off: named, not hidden


@pytest.mark.slow
def test_on_makehumans_average_bodies_through_anny(assets_folder):
    """With anny's average male and female as candidates too (the full topology keeps the helpers)."""
    from morph_body.assets_check import SCALE_TOLERANCE, check_assets

    rows = check_assets(assets_folder, with_anny=True)
    assert {row.name for row in rows if row.reproduced} >= ON_THE_BASE_MESH
    for row in rows:  # a row is reproduced only where its scales are 1; every other row says why
        assert row.reproduced == (max(abs(s - 1) for s in row.scales) <= SCALE_TOLERANCE and row.max_mm <= 2.0)
        assert row.reproduced or row.reason
