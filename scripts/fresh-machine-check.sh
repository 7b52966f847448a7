#!/usr/bin/env bash
# The fresh-machine check (docs/install.md): a clean Debian root with only
# what the Rust toolchain needs to link (gcc, libc6-dev) and to fetch crates
# (ca-certificates), the host's Rust toolchain mounted read-only, a fresh
# clone of the repository, then the README's commands. Runs as root on a
# Debian or Ubuntu host; needs debootstrap and the Debian package mirror.
#
#   scripts/fresh-machine-check.sh [options]
#     --root DIR       where the chroot goes (default /work/fresh-root; not
#                      inside a git work tree); removed at the end
#     --repo PATH|URL  what to clone (default: this repository)
#     --branch NAME    branch to check out (default: the current one)
#     --suite NAME     Debian release (default bookworm)
#     --tests ARGS     what `cargo test` runs (default: everything); e.g.
#                      "--no-run" or "--test video"
#     --display :N     also start the app on this X display (the host's
#                      Xvfb socket is mounted; adds the X/GL run-time
#                      libraries every desktop has)
#     --keep           keep the chroot afterwards (for a second look)
#     --own-registry   download the crates again instead of sharing the
#                      host's cargo registry cache
set -euo pipefail

root=/work/fresh-root
here="$(cd "$(dirname "$0")/.." && pwd)"
repo="$here"
branch="$(git -C "$here" rev-parse --abbrev-ref HEAD)"
suite=bookworm
mirror=http://deb.debian.org/debian
tests=""
display=""
keep=0
share_registry=1
while [ $# -gt 0 ]; do
  case "$1" in
    --root) root="$2"; shift 2 ;;
    --repo) repo="$2"; shift 2 ;;
    --branch) branch="$2"; shift 2 ;;
    --suite) suite="$2"; shift 2 ;;
    --tests) tests="$2"; shift 2 ;;
    --display) display="$2"; shift 2 ;;
    --keep) keep=1; shift ;;
    --own-registry) share_registry=0; shift ;;
    -h|--help) sed -n '2,22p' "$0"; exit 0 ;;
    *) echo "unknown option $1 (--help)" >&2; exit 2 ;;
  esac
done

[ "$(id -u)" = 0 ] || { echo "run as root (debootstrap, chroot, mounts)" >&2; exit 2; }
if git -C "$(dirname "$root")" rev-parse --show-toplevel >/dev/null 2>&1; then
  echo "--root $root is inside a git work tree; choose another place" >&2
  exit 2
fi
rustup_home="${RUSTUP_HOME:-$HOME/.rustup}"
cargo_home="${CARGO_HOME:-$HOME/.cargo}"
[ -x "$cargo_home/bin/cargo" ] || { echo "no Rust toolchain at $cargo_home (install rustup first)" >&2; exit 2; }
command -v debootstrap >/dev/null || { echo "apt-get install debootstrap" >&2; exit 2; }

say() { printf '\n== %s  (%s)\n' "$*" "$(date -u +%H:%M:%S)"; }

mounts=()
bind() { # bind SRC DST [ro]
  mkdir -p "$2"
  mount --bind "$1" "$2"
  [ "${3:-}" = ro ] && mount -o remount,bind,ro "$2"
  mounts+=("$2")
}
rbind() { # rbind SRC DST: SRC with the mounts under it (/sys/fs/cgroup, which
  # slurmd needs), made a slave so that unmounting the copy never
  # propagates back to the host's mounts.
  mkdir -p "$2"
  mount --rbind "$1" "$2"
  mount --make-rslave "$2"
  mounts+=("$2")
}
cleanup() {
  set +e
  for ((i = ${#mounts[@]} - 1; i >= 0; i--)); do umount -l "${mounts[$i]}"; done
  if [ "$keep" = 0 ] && [ -d "$root" ]; then
    # Only after every mount is gone: never delete through a bind mount.
    if ! grep -q " $root" /proc/mounts; then rm -rf --one-file-system "$root"; fi
  fi
}
trap cleanup EXIT

if [ ! -e "$root/etc/debian_version" ]; then
  say "debootstrap --variant=minbase $suite into $root"
  mkdir -p "$root"
  debootstrap --variant=minbase "$suite" "$root" "$mirror" >"$root.debootstrap.log" 2>&1 \
    || { tail -20 "$root.debootstrap.log"; exit 1; }
  rm -f "$root.debootstrap.log"
fi
cp /etc/resolv.conf "$root/etc/resolv.conf"
bind /proc "$root/proc"
rbind /sys "$root/sys"
rbind /dev "$root/dev"

extra=""
if [ -n "$display" ]; then
  extra="libx11-6 libx11-xcb1 libxcursor1 libxrandr2 libxi6 libxkbcommon-x11-0 libgl1 libegl1"
fi
say "apt-get install gcc libc6-dev ca-certificates $extra"
chroot "$root" env DEBIAN_FRONTEND=noninteractive apt-get update -qq
# shellcheck disable=SC2086
chroot "$root" env DEBIAN_FRONTEND=noninteractive \
  apt-get install -y -qq --no-install-recommends gcc libc6-dev ca-certificates $extra >/dev/null
# Certificate authorities the host adds to the system's (an egress proxy
# that re-signs TLS, a campus CA): without them cargo cannot reach
# crates.io from inside. A machine without a proxy needs none of this.
if ls /usr/local/share/ca-certificates/*.crt >/dev/null 2>&1; then
  mkdir -p "$root/usr/local/share/ca-certificates"
  cp /usr/local/share/ca-certificates/*.crt "$root/usr/local/share/ca-certificates/"
  chroot "$root" update-ca-certificates >/dev/null 2>&1 || true
  echo "  host CA certificates added: $(ls /usr/local/share/ca-certificates/*.crt | xargs -n1 basename | tr '\n' ' ')"
fi
chroot "$root" sh -c 'for t in pkg-config clang ffmpeg ffprobe python3 git; do command -v $t >/dev/null && echo "  present: $t"; done; ls /usr/lib/x86_64-linux-gnu/libclang* 2>/dev/null; true'

# The host's toolchain, read-only; the cargo home in the chroot is its own.
bind "$rustup_home" "$root/opt/rustup" ro
bind "$cargo_home/bin" "$root/opt/cargo-bin" ro
mkdir -p "$root/opt/cargo/registry"
if [ "$share_registry" = 1 ] && [ -d "$cargo_home/registry" ]; then
  bind "$cargo_home/registry" "$root/opt/cargo/registry"
fi
if [ -n "$display" ]; then
  bind /tmp/.X11-unix "$root/tmp/.X11-unix"
fi

say "git clone $repo ($branch)"
rm -rf "$root/home/user/poolside"
mkdir -p "$root/home/user"
git clone -q --no-local --branch "$branch" "$repo" "$root/home/user/poolside"
git -C "$root/home/user/poolside" log --oneline -1

inside() { # runs a shell line in the clone, as a user would
  chroot "$root" env -i HOME=/home/user RUSTUP_HOME=/opt/rustup CARGO_HOME=/opt/cargo \
    PATH=/opt/cargo-bin:/usr/local/bin:/usr/bin:/bin TERM=dumb LANG=C.UTF-8 \
    ${display:+DISPLAY=$display} \
    sh -c "cd /home/user/poolside && $1"
}
inside 'cargo --version; rustc --version'

status=0
say "cargo build --release"
start=$(date +%s)
inside 'cargo build --release' || status=1
echo "cargo build --release: $(( $(date +%s) - start )) s"

if [ "$status" = 0 ]; then
  say "start the app without a display (expects its 'no display' message)"
  inside 'unset DISPLAY WAYLAND_DISPLAY; timeout 10 target/release/poolside; echo "exit status $?"' || true
  say "cargo install --path . (reuses the release build) and the desktop entry"
  inside 'cargo install --quiet --locked --path . --root /tmp/install && /tmp/install/bin/poolside --help | head -3 && XDG_DATA_HOME=/tmp/xdg /tmp/install/bin/poolside desktop-entry --install && grep ^Exec= /tmp/xdg/applications/poolside.desktop' || status=1
  if [ -n "$display" ]; then
    say "start the app on $display for 15 s"
    inside "timeout 15 target/release/poolside; s=\$?; [ \$s = 124 ] && echo 'still running after 15 s: the window opened' || echo \"exit status \$s\""
  fi
fi

say "cargo test $tests"
start=$(date +%s)
inside "cargo test $tests 2>&1 | tee /home/user/test.log | grep -E '^(test result|     Running|skipped|error)|FAILED|panicked'" || true
grep -q "^error\|FAILED\|test result: FAILED" "$root/home/user/test.log" && status=1
echo "cargo test $tests: $(( $(date +%s) - start )) s"
grep -E '^test result' "$root/home/user/test.log" | awk '{p+=$4; f+=$6; i+=$8} END {print "total: " p " passed, " f " failed, " i " ignored"}'

say "done: $([ "$status" = 0 ] && echo PASS || echo FAIL)"
exit "$status"
