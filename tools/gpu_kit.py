"""Plan and pack the lean GPU-check kit: only what the target machine lacks (``tools/gpu-check.sh prepare``).

The kit is for a CUDA machine without network access that already holds a Python with torch and
many common packages (by default the CUDA image whose package list is
``tools/cuda-image-packages.txt``; ``--have FILE`` names another list, one ``name`` or
``name==version`` a line, as ``pip freeze`` or ``pip list --format=freeze`` write it).

Planning walks the dependency closure of morph's distributions (their pyproject.toml files in
this checkout, then *this* environment's installed metadata), with the markers evaluated for the target (CPython ``--python``, Linux
x86-64). A package the target has is not carried, and its own dependencies are the target's
business; where the list gives its version, every specifier of the closure on it must admit that
version, or this environment's version is carried instead (it then shadows the target's). A
package the target lacks is carried at this environment's version, as a wheel for the target
(``pip download --only-binary=:all: --python-version … --platform manylinux…``), and its own
dependencies are walked in turn. ``BUILD_ONLY`` names dependencies that only building a prior
needs (the kit carries the built prior), so they are left out with that reason.

The body prior is carried ``xz``-compressed (lossless: the check runs on the very bytes of the
prior built here; float32 PCA bases with many exact zeros pack about 2:1), and unpacked on the
target by ``gpu-check.sh run``.

Writes ``DIR/kit.json`` (what was carried and why, what was left out, the sizes) and
``DIR/requirements.txt`` (the carried third-party wheels, installed *with* dependency
resolution on the target, so a dependency neither the target nor the kit has fails loudly
there). Standard library plus ``packaging`` (vendored by pip when not installed).
"""

from __future__ import annotations

import argparse
import json
import lzma
import re
import shutil
import subprocess
import sys
from importlib import metadata
from pathlib import Path

try:
    from packaging.markers import default_environment
    from packaging.requirements import Requirement
    from packaging.version import InvalidVersion, Version
except ImportError:  # pragma: no cover - pip always vendors it
    from pip._vendor.packaging.markers import default_environment
    from pip._vendor.packaging.requirements import Requirement
    from pip._vendor.packaging.version import InvalidVersion, Version

#: morph's distributions (built from this checkout as wheels), with the extras the check uses
PROJECT = {"morph": ("cuda", "test"), "morph-renderers": (), "morph-body": (), "morph-diffusion": (),
           "morph-metrics": (), "morph-ictface": ()}
PROJECT_FOLDERS = {"morph": ".", "morph-renderers": "plugins/morph-renderers", "morph-body": "plugins/morph-body",
                   "morph-diffusion": "plugins/morph-diffusion", "morph-metrics": "plugins/morph-metrics",
                   "morph-ictface": "plugins/morph-ictface"}
#: needed only to build a prior, which the kit carries built
BUILD_ONLY = {"anny": "only `morph prior build` of the body prior needs it (and warp-lang, 150 MB); "
                      "the kit carries the built prior"}
#: never carried: the target's own CUDA stack
NEVER = re.compile(r"^(torch|torchvision|torchaudio|triton|nvidia-.*|cuda-.*)$")
BUDGET_MIB = 60.0
PLATFORMS = ("manylinux_2_28_x86_64", "manylinux_2_27_x86_64", "manylinux_2_17_x86_64", "manylinux2014_x86_64",
             "manylinux1_x86_64", "manylinux_2_5_x86_64", "linux_x86_64")


def canonical(name: str) -> str:
    """PEP 503 name: lower case, runs of -_. as one '-'."""
    return re.sub(r"[-_.]+", "-", name).lower()


def read_have(path: str | Path) -> dict[str, str | None]:
    """A package list -> {canonical name: version or None}; '#' starts a comment."""
    have: dict[str, str | None] = {}
    for line in Path(path).read_text().splitlines():
        line = line.split("#", 1)[0].strip()
        if not line or line.startswith("-"):
            continue
        if " @ " in line:  # pip freeze's `name @ file:///…` for a local install: the version is unknown
            have[canonical(line.split(" @ ", 1)[0].strip())] = None
            continue
        name, _, version = line.partition("==")
        have[canonical(name.strip())] = version.strip() or None
    return have


def target_environment(python: str) -> dict[str, str]:
    """Marker variables of CPython ``python`` (e.g. "3.12") on Linux x86-64."""
    env = dict(default_environment())
    env.update(python_version=python, python_full_version=f"{python}.0", implementation_name="cpython",
               platform_python_implementation="CPython", sys_platform="linux", platform_system="Linux",
               platform_machine="x86_64", os_name="posix")
    return env


def _project_requirements(distribution: str) -> list[str]:
    """``distribution``'s requirements as this checkout's pyproject.toml declares them (extras marked)."""
    try:
        import tomllib
    except ImportError:  # Python 3.10
        from pip._vendor import tomli as tomllib
    pyproject = Path(__file__).resolve().parents[1] / PROJECT_FOLDERS[distribution] / "pyproject.toml"
    project = tomllib.loads(pyproject.read_text())["project"]
    texts = list(project.get("dependencies", []))
    for extra, requirements in project.get("optional-dependencies", {}).items():
        for text in requirements:
            requirement, _, marker = text.partition(";")
            condition = f'extra == "{extra}"' + (f" and ({marker.strip()})" if marker.strip() else "")
            texts.append(f"{requirement.strip()}; {condition}")
    return texts


def _requirements(distribution: str, extras: tuple[str, ...], env: dict[str, str]) -> list[Requirement]:
    """The requirements of ``distribution`` (with ``extras``) whose markers hold on the target: the
    project's from this checkout, the others' from their installed metadata."""
    wanted = []
    key = canonical(distribution)
    texts = _project_requirements(key) if key in PROJECT_FOLDERS else metadata.requires(distribution)
    for text in texts or []:
        requirement = Requirement(text)
        if requirement.marker is None or any(requirement.marker.evaluate({**env, "extra": extra})
                                             for extra in ("", *extras)):
            wanted.append(requirement)
    return wanted


def _version_here(name: str) -> str | None:
    try:
        return metadata.version(name)
    except metadata.PackageNotFoundError:
        return None


def plan(have: dict[str, str | None], python: str = "3.12", full: bool = False,
         without: tuple[str, ...] = ()) -> dict:
    """What to carry: {"carry": {name: {version, reason, needed_by}}, "present": {…}, "left_out": {…}}.

    ``full``: plan as if the target had nothing but its CUDA stack.
    ``without``: packages left out on purpose (their suites skip on the target and say why).
    """
    env = target_environment(python)
    have = {} if full else have
    left_out = {canonical(name): "left out by --without" for name in without}
    left_out.update(BUILD_ONLY)
    specifiers: dict[str, list[tuple[str, str]]] = {}  # name -> [(specifier, needed by)]

    def clashes(name: str) -> list[str]:
        version = have.get(name)
        return [f"{by} needs {spec}" for spec, by in specifiers.get(name, [])
                if version and spec and not _admits(spec, version)]

    walked: set[str] = set()
    queue = [(name, extras) for name, extras in PROJECT.items()]
    while queue:
        while queue:
            distribution, extras = queue.pop(0)
            key = canonical(distribution)
            if key in walked:
                continue
            walked.add(key)
            for requirement in _requirements(distribution, extras, env):
                name = canonical(requirement.name)
                specifiers.setdefault(name, []).append((str(requirement.specifier), key))
                if name in PROJECT or NEVER.match(name) or name in left_out:
                    continue
                if name in have and not clashes(name):
                    continue  # the target's, with its own dependencies
                if _version_here(name) is None:
                    raise SystemExit(f"gpu-kit: {name} is needed by {key} but not installed here; "
                                     f"pip install it, then prepare again")
                queue.append((requirement.name, tuple(sorted(requirement.extras))))
        # a specifier met later may rule out a version the target has: carry that one too
        queue = [(name, ()) for name in specifiers if name in have and name not in walked and clashes(name)
                 and not NEVER.match(name) and name not in left_out and name not in PROJECT]
    carry = {}
    for name in sorted(walked - set(PROJECT)):
        clash = clashes(name)
        carry[name] = {"version": _version_here(name),
                       "reason": f"the target's {have[name]} does not fit ({'; '.join(clash)})" if clash
                       else "the target lacks it",
                       "needed_by": sorted({by for _, by in specifiers.get(name, [])})}
    present = {name: {"version": have[name] or "unknown (assumed compatible)",
                      "needed_by": sorted({by for _, by in specifiers[name]})}
               for name in sorted(specifiers) if name in have and name not in carry and not NEVER.match(name)}
    return {"python": python, "carry": carry, "present": present,
            "left_out": {name: reason for name, reason in sorted(left_out.items()) if name in specifiers}}


def _admits(specifier: str, version: str) -> bool:
    from packaging.specifiers import SpecifierSet

    try:
        return SpecifierSet(specifier).contains(Version(version), prereleases=True)
    except InvalidVersion:
        return True


def _pip(*args: str) -> None:
    subprocess.run([sys.executable, "-m", "pip", "--disable-pip-version-check", *args], check=True)


def download_wheels(carry: dict[str, dict], python: str, folder: Path) -> None:
    """A wheel per carried package for CPython ``python`` on manylinux x86-64 (built here when PyPI has none)."""
    folder.mkdir(parents=True, exist_ok=True)
    pins = [f"{name}=={info['version']}" for name, info in sorted(carry.items())]
    if not pins:
        return
    platforms = [arg for platform in PLATFORMS for arg in ("--platform", platform)]
    try:
        _pip("download", "--no-deps", "--only-binary=:all:", "--python-version", python, "--implementation", "cp",
             *platforms, "-d", str(folder), *pins)
    except subprocess.CalledProcessError:  # one of them has no wheel: fetch one at a time to find it
        for pin in pins:
            try:
                _pip("download", "--no-deps", "--only-binary=:all:", "--python-version", python,
                     "--implementation", "cp", *platforms, "-d", str(folder), pin)
            except subprocess.CalledProcessError:  # sdist only: pure Python, built here
                _pip("wheel", "--no-deps", "-w", str(folder), pin)


def build_project(root: Path, folder: Path) -> None:
    """morph and its plugins as wheels (pure Python: any CPython >= 3.10)."""
    for distribution, relative in PROJECT_FOLDERS.items():
        package = root / relative
        had_build = (package / "build").exists()
        _pip("wheel", "--no-deps", "--no-build-isolation", "-q", str(package), "-w", str(folder))
        if not had_build:  # setuptools' scratch folder, not ours to keep
            shutil.rmtree(package / "build", ignore_errors=True)
        for stale in package.glob("*.egg-info"):
            if not (root / ".git").exists() or subprocess.run(
                    ["git", "-C", str(root), "ls-files", "--error-unmatch", str(stale)],
                    capture_output=True).returncode:
                shutil.rmtree(stale, ignore_errors=True)


def pack_prior(source: Path, folder: Path) -> Path:
    """``source`` xz-compressed into ``folder`` (lossless; ``gpu-check.sh run`` unpacks it)."""
    folder.mkdir(parents=True, exist_ok=True)
    target = folder / (source.name + ".xz")
    with source.open("rb") as raw, lzma.open(target, "wb", preset=6) as packed:
        shutil.copyfileobj(raw, packed, 1 << 20)
    return target


def sizes(folder: Path) -> dict[str, int]:
    """Bytes under each top-level entry of ``folder``."""
    totals: dict[str, int] = {}
    for path in folder.rglob("*"):
        if path.is_file() and not path.is_symlink():
            top = path.relative_to(folder).parts[0]
            totals[top] = totals.get(top, 0) + path.stat().st_size
    return totals


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="gpu-check.sh prepare", description=__doc__.split("\n\n")[0])
    parser.add_argument("dir", type=Path)
    parser.add_argument("--have", type=Path, default=Path(__file__).with_name("cuda-image-packages.txt"),
                        help="the target's package list (default: the CUDA image's)")
    parser.add_argument("--full", action="store_true",
                        help="the wheels of every package of this environment are in DIR already (gpu-check.sh)")
    parser.add_argument("--python", default="3.12", help="the target's CPython major.minor (default 3.12)")
    parser.add_argument("--without", action="append", default=[], help="leave a package out (repeatable)")
    parser.add_argument("--prior", type=Path, help="the built body prior to carry (default: the cached build)")
    parser.add_argument("--budget-mib", type=float, default=BUDGET_MIB)
    parser.add_argument("--plan-only", action="store_true", help="print the plan as JSON; download nothing")
    args = parser.parse_args(argv)
    root = Path(__file__).resolve().parents[1]
    have = read_have(args.have)
    kit = plan(have, args.python, full=args.full, without=tuple(args.without))
    kit.update(target=str(args.have) if not args.full else "full (nothing but torch assumed)")
    if args.plan_only:
        print(json.dumps(kit, indent=2))
        return 0
    folder = args.dir
    wheels = folder / "wheels"
    if args.full:  # gpu-check.sh wrote requirements.txt and its wheels: every package of this environment
        kit["carry"] = {line.partition("==")[0]: {"version": line.partition("==")[2], "reason": "--full"}
                        for line in (folder / "requirements.txt").read_text().split()}
    else:
        download_wheels(kit["carry"], args.python, wheels)
        (folder / "requirements.txt").write_text(
            "".join(f"{name}=={info['version']}\n" for name, info in sorted(kit["carry"].items())))
    build_project(root, wheels)
    if args.prior is not None or _default_prior() is not None:
        prior = args.prior or _default_prior()
        kit["prior"] = {"file": prior.name, "bytes": prior.stat().st_size,
                        "packed": pack_prior(prior, folder / "cache" / "priors").name, "lossless": True}
    else:
        kit["prior"] = None
        print("gpu-kit: no built body prior in the morph cache (run `morph prior build body` first); the check "
              "will use the tiny test prior and say so", file=sys.stderr)
    shutil.copy2(Path(__file__).with_name("gpu-check.sh"), folder / "gpu-check.sh")
    totals = sizes(folder)
    kit["bytes"] = totals
    total = sum(totals.values()) / 2**20
    kit["total_MiB"] = round(total, 2)
    kit["budget_MiB"] = args.budget_mib
    (folder / "kit.json").write_text(json.dumps(kit, indent=2) + "\n")
    for part, size in sorted(totals.items(), key=lambda item: -item[1]):
        print(f"  {part:<20} {size / 2**20:8.2f} MiB")
    carried = ", ".join(f"{name} {info['version']}" for name, info in sorted(kit["carry"].items()))
    print(f"  carried wheels: {carried or 'none'}")
    print(f"kit {folder}: {total:.2f} MiB in all (budget {args.budget_mib:g} MiB)")
    if total > args.budget_mib and not args.full:
        print(f"gpu-kit: {total:.2f} MiB is over the {args.budget_mib:g} MiB budget; leave a large package out "
              f"with --without NAME (its suites then skip and say why)", file=sys.stderr)
        return 1
    return 0


def _default_prior() -> Path | None:
    """The default body prior's cached build, if there is one (found as morph_body finds it)."""
    try:
        from morph_body.prior import BodyPrior, cached_prior_path
    except ImportError:
        return None
    path = cached_prior_path(BodyPrior.Config())
    return path if path.is_file() else None


if __name__ == "__main__":
    sys.exit(main())
