#!/usr/bin/env bash
# Deploy a bundle made by `make bundle BOARD=<board>` (scripts/bundle.py):
#   DESTDIR=/some/dir scripts/deploy.sh BOARD   unpack the tarball and run its install.sh with
#                                               DESTDIR: the files land under /some/dir (how CI
#                                               tests it; also for a mounted board image)
#   scripts/deploy.sh BOARD user@host           copy the .deb over ssh and install it there:
#                                               scp, then ssh -t host sudo apt install ./file.deb
# Environment: BUNDLE_DIR (default build/bundle), SSH_OPTS (extra ssh/scp options, e.g.
# "-p 2222 -i ~/.ssh/board"), DRY_RUN=1 (print the ssh/scp commands, run nothing).
set -euo pipefail
case ${1:-} in -h | --help) sed -n '2,/^[^#]/{/^#/s/^# \{0,1\}//p}' "$0"; exit 0 ;; esac
cd "$(dirname "$0")/.."

board=${1:-}
host=${2:-}
if [ -z "$board" ]; then
    echo "usage: [DESTDIR=/dir] $0 BOARD [user@host]" >&2
    exit 2
fi
dir=${BUNDLE_DIR:-build/bundle}
shopt -s nullglob
debs=("$dir"/ftedge-"$board"_*.deb)
tars=("$dir"/ftedge-"$board"_*.tar.gz)
if [ ${#debs[@]} -ne 1 ] || [ ${#tars[@]} -ne 1 ]; then
    echo "deploy: expected one ftedge-${board}_*.deb and .tar.gz in $dir, found ${#debs[@]} and ${#tars[@]}; run make bundle BOARD=$board" >&2
    exit 1
fi
deb=${debs[0]}
tarball=${tars[0]}

if [ -n "$host" ]; then
    if [ -n "${DESTDIR:-}" ]; then
        echo "deploy: give either HOST= (install on a board over ssh) or DESTDIR= (install into a folder), not both" >&2
        exit 2
    fi
    name=$(basename "$deb")
    # shellcheck disable=SC2206
    opts=(${SSH_OPTS:-})
    scp_opts=()
    # scp spells the port -P; ssh -p
    for ((i = 0; i < ${#opts[@]}; i++)); do
        if [ "${opts[$i]}" = -p ]; then scp_opts+=(-P); else scp_opts+=("${opts[$i]}"); fi
    done
    copy=(scp "${scp_opts[@]}" "$deb" "$host:/tmp/$name")
    install=(ssh -t "${opts[@]}" "$host" "cd /tmp && sudo apt install -y ./$name && rm -f ./$name && systemctl --no-pager status ftedge | head -n 5")
    echo "deploy: copying $name to $host and installing it with apt (dependencies: libjson-c5, libinih1):"
    echo "  ${copy[*]}"
    echo "  ${install[*]}"
    if [ -n "${DRY_RUN:-}" ]; then
        echo "deploy: DRY_RUN set: nothing run"
        exit 0
    fi
    "${copy[@]}"
    "${install[@]}"
    echo "deploy: installed on $host; logs: ssh $host journalctl -u ftedge -f"
    exit 0
fi

if [ -z "${DESTDIR:-}" ]; then
    echo "deploy: give HOST=user@board (install over ssh) or DESTDIR=/some/dir (install into a folder)" >&2
    echo "        on the board itself: sudo apt install ./$deb" >&2
    exit 2
fi
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
echo "deploy: unpacking $tarball and running install.sh with DESTDIR=$DESTDIR"
tar -xzf "$tarball" -C "$work"
top=$(basename "$tarball" .tar.gz)
DESTDIR=$DESTDIR "$work/$top/install.sh"
