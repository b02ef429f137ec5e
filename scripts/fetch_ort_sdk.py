"""Lay out the ONNX Runtime C SDK the runtime links against, in the release-tarball layout:

  third_party/onnxruntime/include/   C headers, from Debian 13's libonnxruntime-dev
  third_party/onnxruntime/lib/       libonnxruntime.so.<ver> from the pinned onnxruntime wheel
  third_party/onnxruntime/lib/pkgconfig/libonnxruntime.pc

The headers come through a private apt configuration made from this system's own Debian
source lines (scripts/private_apt.py) with the release swapped for trixie, so the system's
apt state is untouched.
The C API is versioned: the 1.21 headers work against the newer wheel library.
Idempotent: does nothing when the SDK already matches the installed wheel.
"""

from __future__ import annotations

import argparse
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

from private_apt import AptError, apt_download, debian_sources

HEADER_PACKAGE = "libonnxruntime-dev"
HEADER_SUITE = "trixie"


def system_codename() -> str:
    text = Path("/etc/os-release").read_text()
    match = re.search(r"^VERSION_CODENAME=(\w+)", text, re.M)
    if not match:
        sys.exit("fetch_ort_sdk: /etc/os-release names no VERSION_CODENAME; pass --headers-deb FILE")
    return match.group(1)


def swap_suite(suites: str, codename: str) -> str:
    return " ".join(re.sub(rf"^{codename}(?=$|-)", HEADER_SUITE, s) for s in suites.split())


def download_header_deb(work: Path) -> Path:
    codename = system_codename()
    try:
        return apt_download([HEADER_PACKAGE], work, debian_sources(lambda suite: swap_suite(suite, codename)))[0]
    except AptError as err:
        sys.exit(f"fetch_ort_sdk: {err}; pass --headers-deb FILE")


def wheel_library() -> Path:
    import onnxruntime

    libs = sorted((Path(onnxruntime.__file__).parent / "capi").glob("libonnxruntime.so.*"))
    if not libs:
        sys.exit("fetch_ort_sdk: the onnxruntime wheel has no capi/libonnxruntime.so.*; reinstall it")
    return libs[-1]


def write_pkgconfig(root: Path, version: str) -> None:
    pc = root / "lib" / "pkgconfig" / "libonnxruntime.pc"
    pc.parent.mkdir(parents=True, exist_ok=True)
    pc.write_text(f"prefix={root.resolve()}\nlibdir=${{prefix}}/lib\nincludedir=${{prefix}}/include\n\n"
                  f"Name: onnxruntime\nDescription: ONNX Runtime (headers {HEADER_PACKAGE}, library from the wheel)\n"
                  f"Version: {version}\nLibs: -L${{libdir}} -lonnxruntime\nCflags: -I${{includedir}}\n")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--root", type=Path, default=Path("third_party/onnxruntime"), help="SDK folder")
    parser.add_argument("--headers-deb", type=Path, help=f"use this {HEADER_PACKAGE} .deb instead of apt")
    args = parser.parse_args()

    lib = wheel_library()
    version = lib.name.split(".so.", 1)[1]
    root: Path = args.root
    stamp = root / "VERSION"
    if stamp.is_file() and stamp.read_text().strip() == version and (root / "include" / "onnxruntime_c_api.h").is_file():
        print(f"ONNX Runtime C SDK {version} already in {root}")
        return 0

    with tempfile.TemporaryDirectory(prefix="ort-sdk-") as tmp:
        work = Path(tmp)
        deb = args.headers_deb or download_header_deb(work)
        subprocess.run(["dpkg-deb", "-x", str(deb), str(work / "deb")], check=True)
        headers = work / "deb" / "usr" / "include" / "onnxruntime"
        if not (headers / "onnxruntime_c_api.h").is_file():
            sys.exit(f"fetch_ort_sdk: {deb.name} has no onnxruntime_c_api.h")
        staged = work / "sdk"
        shutil.copytree(headers, staged / "include")
        (staged / "lib").mkdir()
        shutil.copy2(lib, staged / "lib" / lib.name)
        (staged / "lib" / "libonnxruntime.so.1").symlink_to(lib.name)
        (staged / "lib" / "libonnxruntime.so").symlink_to("libonnxruntime.so.1")
        (staged / "VERSION").write_text(version + "\n")
        if root.exists():
            shutil.rmtree(root)
        root.parent.mkdir(parents=True, exist_ok=True)
        shutil.move(str(staged), str(root))
    write_pkgconfig(root, version)
    print(f"ONNX Runtime C SDK {version} (headers from {HEADER_PACKAGE}) in {root}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
