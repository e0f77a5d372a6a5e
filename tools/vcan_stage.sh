#!/usr/bin/env bash
# Real-SocketCAN test stage: runs `pytest -m vcan tests/vcan` inside a guest kernel.
#
# The host kernel may have no CAN support at all (AF_CAN refused, no vcan), so this boots
# Debian's stock kernel (package linux-image-amd64) under qemu with virtme-ng: the guest sees
# the host's root filesystem read-only over 9p (so the repo and its .venv, whose python links to
# /root/.pyenv/..., are at the same paths), plus build/vcan/ read-write for the results. The
# guest has no network device besides lo (vng adds none unless --network is given) and vcan0.
#
# KVM hangs on this machine class, so the guest is always emulated (--disable-kvm): boot plus
# imports take a minute or two. The guest run is bounded by VCAN_STAGE_TIMEOUT_S (default 900).
#
# Exit status: 0 only if the guest booted, created vcan0, and pytest ran at least one vcan
# test, skipped none and passed. The guest writes its progress and pytest's exit code to
# build/vcan/status (vng --exec does not reliably propagate exit codes) and a JUnit report to
# build/vcan/junit.xml; both are removed before each boot so stale results never count.
#
# Idempotent: installs only what is missing (apt packages via dpkg-query, virtme-ng in its own
# venv, by default ~/.cache/exohil/vng-venv, reused across clones), so a rerun goes straight
# to the boot.
#
# Environment (all optional):
#   VCAN_STAGE_TIMEOUT_S  bound on the guest run, s (default 900)
#   VCAN_STAGE_KERNEL     guest kernel image (default: newest /boot/vmlinuz-* with vcan.ko)
#   VCAN_STAGE_CPUS       guest CPUs (default 2)      VCAN_STAGE_MEMORY  guest RAM (default 2G)
#   EXOHIL_VNG_VENV       where virtme-ng is installed when no vng is on PATH
set -euo pipefail

export DEBIAN_FRONTEND=noninteractive
STAGE_START=$(date +%s)
REPO=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd -P)
OUT="$REPO/build/vcan"
PY="$REPO/.venv/bin/python"
TIMEOUT_S="${VCAN_STAGE_TIMEOUT_S:-900}"
VNG_VENV="${EXOHIL_VNG_VENV:-${XDG_CACHE_HOME:-$HOME/.cache}/exohil/vng-venv}"
VNG_VERSION="1.42"
# busybox-static: virtme-ng builds its guest initramfs from a static busybox.
APT_PACKAGES=(qemu-system-x86 linux-image-amd64 can-utils busybox-static)

say() { printf 'vcan-stage: %s\n' "$*"; }
die() {
    printf 'vcan-stage: FAIL: %s\n' "$*" >&2
    exit 1
}
on_exit() {
    local rc=$?
    say "stage took $(($(date +%s) - STAGE_START)) s (exit status $rc)"
}
trap on_exit EXIT

as_root() {
    if [ "$(id -u)" -eq 0 ]; then
        "$@"
    elif command -v sudo >/dev/null 2>&1; then
        sudo -n "$@"
    else
        die "need root to run: $*"
    fi
}

# --- 1. host packages -------------------------------------------------------------------------
missing=()
for pkg in "${APT_PACKAGES[@]}"; do
    if ! dpkg-query -W -f='${Status}' "$pkg" 2>/dev/null | grep -q 'install ok installed'; then
        missing+=("$pkg")
    fi
done
if [ "${#missing[@]}" -gt 0 ]; then
    say "installing ${missing[*]} (apt)"
    t0=$(date +%s)
    as_root apt-get update -q -o Acquire::Retries=3 || die "apt-get update failed"
    as_root apt-get install -y -q --no-install-recommends -o Acquire::Retries=3 \
        -o Dpkg::Options::=--force-confdef -o Dpkg::Options::=--force-confold \
        "${missing[@]}" || die "apt-get install ${missing[*]} failed"
    say "apt install took $(($(date +%s) - t0)) s"
fi
for cmd in qemu-system-x86_64 candump; do
    command -v "$cmd" >/dev/null 2>&1 || die "$cmd not on PATH after installing ${APT_PACKAGES[*]}"
done

# --- 2. virtme-ng (its own venv: a host tool, not a project dependency) ------------------------
if ! { command -v vng && command -v virtme-run; } >/dev/null 2>&1; then
    if [ ! -x "$VNG_VENV/bin/vng" ]; then
        say "installing virtme-ng==$VNG_VERSION into $VNG_VENV"
        command -v python3 >/dev/null 2>&1 || die "python3 not found (needed for virtme-ng)"
        python3 -m venv "$VNG_VENV" || die "cannot create venv $VNG_VENV"
        "$VNG_VENV/bin/pip" install -q --disable-pip-version-check "virtme-ng==$VNG_VERSION" ||
            die "pip install virtme-ng==$VNG_VERSION failed"
    fi
    # vng runs virtme-run from PATH.
    export PATH="$VNG_VENV/bin:$PATH"
fi
say "virtme-ng: $(command -v vng) ($(vng --version 2>&1 | head -n 1))"

# --- 3. guest kernel --------------------------------------------------------------------------
KERNEL="${VCAN_STAGE_KERNEL:-}"
if [ -z "$KERNEL" ]; then
    while IFS= read -r image; do
        version="${image#/boot/vmlinuz-}"
        if [ -n "$(find "/lib/modules/$version" -name 'vcan.ko*' -print -quit 2>/dev/null)" ]; then
            KERNEL="$image"
            break
        fi
    done < <(find /boot -maxdepth 1 -name 'vmlinuz-*' -print 2>/dev/null | sort -V -r)
fi
[ -n "$KERNEL" ] || die "no /boot/vmlinuz-* with a vcan module in /lib/modules (linux-image-amd64)"
[ -r "$KERNEL" ] || die "guest kernel $KERNEL not readable"
say "guest kernel: $KERNEL"

# --- 4. project venv (the guest uses the very same one) ----------------------------------------
[ -x "$PY" ] || die "$PY missing: create the venv first (python3 -m venv .venv && .venv/bin/pip install -e '.[dev]')"
"$PY" -c 'import can, pytest, exohil.transport, drives.frame' ||
    die "$PY cannot import the project (pip install -e '.[dev]')"

# Python start-up in the guest is dominated by 9p round trips: vng mounts the shared host root
# uncached. The venv and its base interpreter are therefore also exported as separate read-only
# shares, which the guest remounts with cache=loose (a fixed snapshot for the run): every
# python process then starts several times faster. Should a remount fail, the guest falls back
# to the uncached view of the same files, which is only slower.
cached_dirs=()
for dir in "$(cd "$REPO/.venv" && pwd -P)" "$("$PY" -c 'import os, sys; print(os.path.realpath(sys.base_prefix))')"; do
    case "$dir" in / | /usr | /usr/*) continue ;; esac
    [[ " ${cached_dirs[*]} " == *" $dir "* ]] || cached_dirs+=("$dir")
done

# --- 5. guest script --------------------------------------------------------------------------
mkdir -p "$OUT"
rm -f "$OUT/status" "$OUT/junit.xml" "$OUT/console.log"
{
    echo '#!/bin/sh'
    echo '# Generated by tools/vcan_stage.sh; runs inside the guest kernel.'
    printf 'REPO=%q\nOUT=%q\nPY=%q\nCACHED_DIRS=%q\n' "$REPO" "$OUT" "$PY" "${cached_dirs[*]}"
    cat <<'GUEST'
note() { echo "$1" >>"$OUT/status"; }
note "guest=started"
echo "vcan-guest: kernel $(uname -r), $(nproc) cpu(s), up after $(cut -d' ' -f1 /proc/uptime) s"
for dir in $CACHED_DIRS; do
    tag=$(awk -v d="$dir" '$2 == d && $3 == "9p" { print $1 }' /proc/mounts)
    if [ -n "$tag" ] && umount "$dir" &&
        mount -t 9p -o ro,trans=virtio,version=9p2000.L,access=any,msize=524288,cache=loose \
            "$tag" "$dir"; then
        echo "vcan-guest: $dir cached (9p cache=loose)"
    else
        echo "vcan-guest: note: $dir left uncached (slower, still correct)"
    fi
done
if ! { modprobe vcan && ip link add dev vcan0 type vcan && ip link set up vcan0; } ||
    [ ! -e /sys/class/net/vcan0 ]; then
    note "vcan=failed"
    echo "vcan-guest: FAIL: cannot create vcan0"
    exit 1
fi
note "vcan=ok"
echo "vcan-guest: interfaces: $(ls /sys/class/net | tr '\n' ' ')"
# Cheap check that the repo and the venv (symlinks into /root/.pyenv) resolve in the guest.
if ! cd "$REPO" || ! "$PY" -c 'import sys' || [ ! -f tests/vcan/conftest.py ]; then
    note "venv=broken"
    echo "vcan-guest: FAIL: $REPO or its venv $PY is not usable in the guest"
    exit 1
fi
note "venv=ok"
# -p no:hypothesispytest: the vcan tests use no hypothesis, and loading its plugin costs
# about a fifth of the guest's pytest start-up under emulation.
EXOHIL_REQUIRE_VCAN=1 PYTHONDONTWRITEBYTECODE=1 "$PY" -m pytest -m vcan tests/vcan -v -rA \
    -p no:cacheprovider -p no:hypothesispytest --junitxml="$OUT/junit.xml"
rc=$?
echo "vcan-guest: pytest done after $(cut -d' ' -f1 /proc/uptime) s of guest uptime"
note "pytest_rc=$rc"
echo "VCAN_STAGE_PYTEST_RC=$rc"
exit "$rc"
GUEST
} >"$OUT/guest.sh"

# --- 6. boot ----------------------------------------------------------------------------------
say "booting the guest (emulated, no KVM; bounded by ${TIMEOUT_S} s)"
boot_start=$(date +%s)
set +e
(cd "$REPO" && timeout --kill-after=30 "$TIMEOUT_S" vng --disable-kvm --force-9p \
    --cpus "${VCAN_STAGE_CPUS:-2}" --memory "${VCAN_STAGE_MEMORY:-2G}" \
    --run "$KERNEL" --user root --rwdir="$OUT" "${cached_dirs[@]/#/--rodir=}" \
    --exec "sh $(printf '%q' "$OUT/guest.sh")" </dev/null 2>&1) | tee "$OUT/console.log"
vng_rc=${PIPESTATUS[0]}
set -e
say "guest run took $(($(date +%s) - boot_start)) s (vng exit status $vng_rc)"

# --- 7. verdict: from the files the guest wrote, never from vng's exit status alone ------------
status_of() { sed -n "s/^$1=//p" "$OUT/status" 2>/dev/null | tail -n 1; }
[ "$vng_rc" -ne 124 ] && [ "$vng_rc" -ne 137 ] ||
    die "guest timed out after ${TIMEOUT_S} s (console: $OUT/console.log)"
[ "$(status_of guest)" = started ] ||
    die "guest did not start or never ran $OUT/guest.sh (vng exit status $vng_rc; console: $OUT/console.log)"
[ "$(status_of vcan)" = ok ] || die "vcan0 could not be created in the guest (modprobe vcan / ip link)"
[ "$(status_of venv)" = ok ] || die "repo or venv not usable inside the guest"
pytest_rc="$(status_of pytest_rc)"
[ -n "$pytest_rc" ] || die "pytest did not finish in the guest (no exit code recorded)"
[ -s "$OUT/junit.xml" ] || die "no JUnit report from the guest (pytest exit status $pytest_rc)"
read -r tests failures errors skipped < <("$PY" - "$OUT/junit.xml" <<'PYEOF'
import sys
import xml.etree.ElementTree as ET

root = ET.parse(sys.argv[1]).getroot()
suites = [root] if root.tag == "testsuite" else root.findall("testsuite")
keys = ("tests", "failures", "errors", "skipped")
print(*(sum(int(s.get(k, 0)) for s in suites) for k in keys))
PYEOF
)
ran=$((tests - skipped))
[ "$ran" -gt 0 ] || die "zero vcan tests ran in the guest (collected $tests, skipped $skipped, pytest exit status $pytest_rc)"
[ "$skipped" -eq 0 ] || die "$skipped vcan test(s) skipped in the guest: every one must run there"
[ "$pytest_rc" -eq 0 ] && [ "$failures" -eq 0 ] && [ "$errors" -eq 0 ] ||
    die "vcan tests failed in the guest: $failures failed, $errors errors (pytest exit status $pytest_rc)"
say "PASSED: $ran vcan test(s) ran and passed in the guest ($(basename "$KERNEL"))"
