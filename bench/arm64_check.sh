#!/bin/sh
# The product on arm64 Debian 12 (Python 3.11), checked in an emulated root.
#
# Builds an arm64 Debian 12 root with debootstrap (run through qemu-user and binfmt_misc),
# copies the committed tree (git archive HEAD) into it, installs it the way the README's
# `make run` / `make test` do (the Makefile's .venv target: pip from PyPI, then the acados
# check), and runs what the check needs: a `--fast` hover, which must end in DONE with no
# failsafe, and the unit tests. It prints what differs on arm64: the wheels' platform tags,
# the compiler, the acados solver's compile flags and the BLASFEO target it links against.
# Then it counts the instructions per tick on arm64 (python -m bench.tick_instructions
# --qemu): valgrind cannot run the flight there, so qemu-user counts them with
# bench/qemu_insn_count.c, a TCG plugin (its qemu is the root's own qemu-user:amd64, from
# the same Debian release as the plugin's header, which only qemu's source package has).
#
# Usage (as root):  nice -n 10 bench/arm64_check.sh [ROOT_DIR]
#   ROOT_DIR defaults to /var/tmp/sav-arm64/root. An existing root (and its .venv and solver
#   cache) is reused; delete ROOT_DIR to start from nothing.
#
# Prerequisites on the host (x86_64 Debian/Ubuntu): root; `apt-get install qemu-user-static
# binfmt-support debootstrap gcc`, which registers qemu-aarch64 in binfmt_misc with the F
# flag (checked below; where binfmt_misc is not mounted, as in a container without systemd:
# `mount -t binfmt_misc binfmt_misc /proc/sys/fs/binfmt_misc; update-binfmts --enable`;
# gcc: the plugin is a library of the host's); deb.debian.org and pypi.org reachable
# (behind a TLS-inspecting proxy, its CA in the host's /usr/local/share/ca-certificates:
# the root is given those); about 3 GB free under ROOT_DIR.
#
# Run time on the 2-core development VM (shared with other work, load average 5-11),
# measured 2026-12-22: the root 16 min, the install 8 min, the unit tests about 30 min (each
# acados solver the tests use is generated and compiled under emulation), the hover a few
# minutes. Emulated time says nothing about arm64 hardware: it is not a speed figure.
set -eu

ROOT=${1:-/var/tmp/sav-arm64/root}
SUITE=bookworm
MIRROR=${DEBIAN_MIRROR:-http://deb.debian.org/debian}
REPO=$(cd "$(dirname "$0")/.." && pwd)
SRC=/root/sav-offboard

say() { printf '== %s\n' "$*"; }
fail() { printf 'arm64 check FAILED: %s\n' "$*" >&2; exit 1; }

[ "$(id -u)" -eq 0 ] || fail "run as root (debootstrap and chroot need it)"
for tool in debootstrap chroot git cc tar; do
    command -v "$tool" >/dev/null || fail "$tool missing: apt-get install debootstrap git gcc"
done
binfmt=/proc/sys/fs/binfmt_misc/qemu-aarch64
[ -r "$binfmt" ] || fail "no qemu-aarch64 in binfmt_misc: apt-get install qemu-user-static binfmt-support (binfmt_misc mounted?)"
# F: the interpreter is opened at registration, so it need not exist inside the root
grep -q '^flags:.*F' "$binfmt" || fail "qemu-aarch64 is registered without the F flag"

if [ ! -f "$ROOT/.sav-root-complete" ]; then
    say "debootstrap arm64 $SUITE into $ROOT"
    rm -rf "$ROOT"
    mkdir -p "$ROOT"
    debootstrap --arch=arm64 --variant=minbase \
        --include=python3,python3-venv,python3-dev,make,gcc,g++,libc6-dev,ca-certificates,procps \
        "$SUITE" "$ROOT" "$MIRROR"
    touch "$ROOT/.sav-root-complete"
fi

say "copy the committed tree ($(git -C "$REPO" rev-parse --short HEAD)) to $SRC"
mkdir -p "$ROOT$SRC"
# keep .venv (the install) between runs; everything else comes fresh from HEAD
find "$ROOT$SRC" -mindepth 1 -maxdepth 1 ! -name .venv -exec rm -rf {} +
git -C "$REPO" archive HEAD | tar -x -C "$ROOT$SRC"
cp /etc/resolv.conf "$ROOT/etc/resolv.conf"
# A network that inspects TLS has its CA among the host's local ones: the root trusts
# them too (a bundle of Debian's CAs and the host's, for pip)
BUNDLE=/etc/ssl/certs/sav-check-bundle.pem
cat "$ROOT/etc/ssl/certs/ca-certificates.crt" /usr/local/share/ca-certificates/*.crt \
    > "$ROOT$BUNDLE" 2>/dev/null || true

unmount() {
    for m in dev/shm dev/pts dev sys proc; do
        mountpoint -q "$ROOT/$m" && umount -l "$ROOT/$m"
    done
    return 0
}
trap unmount EXIT INT TERM
mountpoint -q "$ROOT/proc" || mount -t proc proc "$ROOT/proc"
mountpoint -q "$ROOT/sys" || mount -t sysfs sys "$ROOT/sys"
mountpoint -q "$ROOT/dev" || mount --bind /dev "$ROOT/dev"
# the gripper is a pty and the tests open more: a devpts of the root's own
mountpoint -q "$ROOT/dev/pts" || mount -t devpts -o newinstance,ptmxmode=0666 devpts "$ROOT/dev/pts"
mountpoint -q "$ROOT/dev/shm" || mount -t tmpfs tmpfs "$ROOT/dev/shm"

in_root() {
    env -i HOME=/root LANG=C.UTF-8 PATH=/usr/local/bin:/usr/bin:/bin:/usr/sbin:/sbin \
        PIP_CERT=$BUNDLE SSL_CERT_FILE=$BUNDLE PIP_DISABLE_PIP_VERSION_CHECK=1 \
        chroot "$ROOT" /bin/sh -ec "cd $SRC; $1"
}

in_root 'uname -m; python3 --version; gcc --version | head -n 1'
[ "$(in_root 'uname -m')" = aarch64 ] || fail "the root does not run as aarch64"

say "install: make .venv/.installed (the first step of make run / make test)"
in_root 'make .venv/.installed'

say "wheels installed (platform tags) and what was built from source"
in_root '.venv/bin/python - <<EOF
import importlib.metadata as md
for dist in sorted(md.distributions(), key=lambda d: d.metadata["Name"].lower()):
    wheel = dist.read_text("WHEEL") or ""
    tags = [l.split(": ", 1)[1] for l in wheel.splitlines() if l.startswith("Tag: ")]
    arch = [t for t in tags if not t.endswith("-any")]
    if arch or not tags:
        name, shown = dist.metadata["Name"], " ".join(tags) or "no WHEEL (built here)"
        print(f"  {name} {dist.version}: {shown}")
EOF'

say "acados environment"
in_root '.venv/bin/python -m sav_offboard.control.acados_env --check'

say "--fast hover"
in_root '.venv/bin/sav-offboard --sitl --fast --scenario hover --summary-json /tmp/hover.json'
in_root '.venv/bin/python - <<EOF
import json, sys
s = json.load(open("/tmp/hover.json"))
print("  final state", s["final_state"], "failsafes", s["failsafes"], "rmse_m", s["rmse_m"])
sys.exit(0 if s["final_state"] == "DONE" and not s["failsafes"] else 1)
EOF' || fail "the --fast hover did not end in DONE without failsafes"

say "acados solver build on arm64 (compile flags, BLASFEO target)"
in_root 'mk=$(ls -t /root/.cache/sav-offboard/acados/solvers/*/c_generated_code/Makefile | head -n 1)
grep -E "^(CC|CFLAGS|LDFLAGS|LDLIBS) *[:+]?=" "$mk" || true
inc=$(.venv/bin/python -c "import acados, pathlib; print(pathlib.Path(acados.__file__).parent / \"install/include\")")
echo "  BLASFEO: $(grep -h -E "^#define (TARGET_[A-Z0-9_]+|LA_[A-Z_]+)$" "$inc/blasfeo/include/blasfeo_target.h" | tr "\n" " ")"'

say "instructions per tick on arm64 (bench.tick_instructions --qemu)"
# valgrind 3.19 aborts on the DWARF unwind information of numpy's OpenBLAS for aarch64;
# qemu-user counts the guest's instructions instead. Its amd64 build runs natively in the
# root (multiarch); Debian's static qemu-user, which binfmt uses, cannot load plugins.
in_root "dpkg --print-foreign-architectures | grep -qx amd64 || dpkg --add-architecture amd64
echo 'deb-src $MIRROR $SUITE main' > /etc/apt/sources.list.d/sav-qemu-src.list
apt-get update -q
DEBIAN_FRONTEND=noninteractive apt-get install -y -q --no-install-recommends qemu-user:amd64
version=\$(dpkg-query -W -f '\${source:Version}' qemu-user:amd64)
mkdir -p /var/tmp/qemu-src && cd /var/tmp/qemu-src
ls qemu_*.orig.tar.xz >/dev/null 2>&1 || apt-get source -q --download-only qemu=\$version
/usr/bin/qemu-aarch64 --version | head -n 1"
inc=$(mktemp -d)
tar -xJf "$ROOT"/var/tmp/qemu-src/qemu_*.orig.tar.xz -C "$inc" --strip-components=3 \
    --wildcards '*/include/qemu/qemu-plugin.h'
cc -O2 -shared -fPIC -I"$inc" -o "$ROOT/var/tmp/libsavinsn.so" "$ROOT$SRC/bench/qemu_insn_count.c"
rm -rf "$inc"
in_root '.venv/bin/python -m bench.tick_instructions --json \
    --qemu /usr/bin/qemu-aarch64 --qemu-plugin /var/tmp/libsavinsn.so' \
    || fail "the instructions per tick were not counted"

say "unit tests"
# last: the longest step (each acados solver they use is built under emulation)
# One test holds the real-time driver to the wall clock (a tick of 10 ms skipped only where
# it overran): emulated Python overruns periods of its own (1 of 576 failed so, 2026-12-22).
# It says nothing about arm64, and is left to hardware.
in_root '.venv/bin/python -m pytest -q -p no:cacheprovider tests/unit \
    --deselect tests/unit/test_drivers.py::test_real_time_ticks_at_absolute_deadlines_and_skips_overrun_periods'

say "arm64 check passed"
