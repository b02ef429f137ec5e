"""Download Debian packages through a private apt configuration, leaving the system's apt alone.

The configuration is made from this system's own Debian source lines (third-party sources are
skipped), optionally with the release swapped (fetch_ort_sdk.py: trixie headers on bookworm) or
for a foreign architecture (fetch_cross_sdk.py: arm64 libraries for the sysroot). Lists, cache
and status all live under a work folder the caller owns.
"""

from __future__ import annotations

import re
import subprocess
from collections.abc import Callable
from pathlib import Path

APT_SOURCES = [Path("/etc/apt/sources.list"), *sorted(Path("/etc/apt/sources.list.d").glob("*.list")),
               *sorted(Path("/etc/apt/sources.list.d").glob("*.sources"))]


class AptError(RuntimeError):
    pass


def is_debian_source(text: str) -> bool:
    """Only the Debian archive (signed by its keyring, or a /debian path), never third parties."""
    return "debian-archive-keyring" in text or re.search(r"://[^ ]+/debian(-security)?/?(\s|$)", text) is not None


def debian_sources(map_suite: Callable[[str], str] = lambda suite: suite) -> str:
    """The system's enabled Debian sources as deb822 stanzas, each suite passed through map_suite.

    Architecture restrictions and one-line options ([signed-by=...]) are dropped: apt then uses
    its trusted keyrings and the architecture the caller asks for.
    """
    stanzas: list[str] = []
    for path in APT_SOURCES:
        if not path.is_file():
            continue
        text = path.read_text()
        if path.suffix == ".sources":
            for stanza in re.split(r"\n\s*\n", text.strip()):
                if not is_debian_source(stanza) or re.search(r"^Enabled:\s*no", stanza, re.M | re.I):
                    continue
                stanza = re.sub(r"^Architectures:.*\n?", "", stanza, flags=re.M | re.I)
                stanza = re.sub(r"^(Suites:)\s*(.*)$",
                                lambda m: f"{m.group(1)} {' '.join(map(map_suite, m.group(2).split()))}",
                                stanza, flags=re.M)
                stanzas.append(stanza.strip())
        else:
            for line in text.splitlines():
                fields = line.split("#", 1)[0].split()
                if len(fields) >= 4 and fields[0] == "deb" and is_debian_source(line):
                    uri, suite, *comps = [f for f in fields[1:] if not f.startswith("[")]
                    stanzas.append(f"Types: deb\nURIs: {uri}\nSuites: {map_suite(suite)}\nComponents: {' '.join(comps)}")
    if not stanzas:
        raise AptError("no Debian apt sources found in /etc/apt")
    return "\n\n".join(stanzas) + "\n"


def apt_download(packages: list[str], work: Path, sources: str, architecture: str | None = None) -> list[Path]:
    """apt-get update + download of packages into work/debs, with sources as the only source list."""
    etc = work / "etc"
    (etc / "sources.list.d").mkdir(parents=True)
    (etc / "sources.list").write_text("")
    (etc / "sources.list.d" / "private.sources").write_text(sources)
    for d in ("lists/partial", "cache/archives/partial", "debs"):
        (work / d).mkdir(parents=True)
    opts = [f"-oDir::Etc::sourcelist={etc / 'sources.list'}", f"-oDir::Etc::sourceparts={etc / 'sources.list.d'}",
            f"-oDir::State::Lists={work / 'lists'}", f"-oDir::Cache={work / 'cache'}",
            "-oDir::State::status=/dev/null", "-oAPT::Sandbox::User=root", "-oAcquire::Languages=none", "-qq"]
    if architecture:
        opts += [f"-oAPT::Architecture={architecture}", f"-oAPT::Architectures::={architecture}"]
    for cmd in (["update"], ["download", *packages]):
        done = subprocess.run(["apt-get", *opts, *cmd], cwd=work / "debs", capture_output=True, text=True)
        if done.returncode != 0:
            what = f" ({architecture})" if architecture else ""
            raise AptError(f"apt-get {cmd[0]}{what} failed: {(done.stderr or done.stdout).strip()[-1500:]}")
    debs = sorted((work / "debs").glob("*.deb"))
    if len(debs) != len(packages):
        raise AptError(f"apt-get download gave {len(debs)} .debs for {len(packages)} packages")
    return debs
