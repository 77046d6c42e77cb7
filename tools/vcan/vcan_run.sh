#!/usr/bin/env bash
# vcan_run.sh: run a command with vcan interfaces on a real Linux SocketCAN stack.
#
#   tools/vcan/vcan_run.sh [OPTIONS] -- COMMAND [ARGS...]
#
# If the host kernel can create vcan interfaces (root, AF_CAN, vcan module), COMMAND runs
# directly on the host, in a private network namespace that holds vcan0..vcanN-1.
# Otherwise a Debian kernel is booted under QEMU (TCG) with the host's root file system
# shared in over 9p, and COMMAND runs as root in a chroot of it, at the same paths, with
# the same environment. The exit status is COMMAND's. See tools/vcan/README.md.
set -euo pipefail

SELF="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd -P)/$(basename "${BASH_SOURCE[0]}")"
SCRIPT_DIR="$(dirname "$SELF")"
REPO="$(cd "$SCRIPT_DIR/../.." && pwd -P)"
PROG="vcan_run"

# Exit codes of the harness itself (COMMAND's own status is passed through otherwise).
EX_TIMEOUT=124
EX_HARNESS=125

say() { [[ "${VERBOSE:-0}" == 1 ]] && echo "$PROG: $*" >&2; return 0; }
warn() { echo "$PROG: $*" >&2; }
die() { echo "$PROG: ERROR: $*" >&2; exit "$EX_HARNESS"; }

usage() {
    cat <<'EOF'
usage: tools/vcan/vcan_run.sh [OPTIONS] -- COMMAND [ARGS...]

Runs COMMAND (as root, stdin = /dev/null) with vcan0..vcanN-1 (classic CAN: mtu 16, up)
on a real Linux SocketCAN stack: directly on the host if its kernel supports vcan,
else inside a QEMU VM that sees the host's file system at the same paths.

Options:
  --ifaces N        number of vcan interfaces (default 1)
  --timeout SECS    kill everything after SECS seconds (boot included) and exit 124
                    (default 600)
  --txqueuelen N    txqueuelen of the vcan interfaces (default 1000)
  --out DIR         create DIR on the host, make it writable for COMMAND and export
                    VCAN_OUT=DIR (absolute path; same path inside and outside the VM)
  --rw DIR          also make existing host directory DIR writable in the VM
                    (repeatable; the repository is writable unless --ro-repo)
  --ro-repo         do not make the repository writable in the VM
  --mode MODE       auto (default), host or vm (also: VCAN_RUN_MODE)
  --stats           after COMMAND, print the vcan counters (ip -s link) to stderr
  -v, --verbose     progress, timings and the guest console on stderr
  -h, --help        this help

Environment seen by COMMAND: the caller's, plus VCAN_MODE=host|vm,
VCAN_IFACES="vcan0 ...", and VCAN_OUT if --out was given.
Exit status: COMMAND's; 124 on timeout; 125 if the harness itself failed.
Tuning (VM): VCAN_VM_DIR (cache + temp dirs, default <repo>/build/vm), VCAN_KERNEL
(vmlinuz path), VCAN_VM_MEM (MiB, 1024), VCAN_VM_SMP (2), VCAN_VM_ACCEL (tcg,thread=multi),
VCAN_KEEP=1 (keep the per-run share dir).
EOF
}

# ----------------------------------------------------------------------------------
# Shared by both modes: create the interfaces in the current network namespace.
setup_ifaces() {
    local n="$1" txq="$2" i
    ip link set dev lo up 2>/dev/null || true
    VCAN_IFACES=""
    for ((i = 0; i < n; i++)); do
        ip link add dev "vcan$i" type vcan || return 1
        ip link set dev "vcan$i" mtu 16 txqueuelen "$txq" || return 1
        ip link set dev "vcan$i" up || return 1
        VCAN_IFACES="${VCAN_IFACES:+$VCAN_IFACES }vcan$i"
    done
    export VCAN_IFACES
}

print_stats() {
    local i
    echo "---- $PROG: vcan statistics ($VCAN_MODE)"
    for i in $VCAN_IFACES; do ip -s -d link show dev "$i"; done
    echo "---- /proc/net/softnet_stat (col 2 = backlog drops, hex)"
    cat /proc/net/softnet_stat
}

# ----------------------------------------------------------------------------------
# Internal entry points (the script re-invokes itself).

# __netns N TXQ STATS -- CMD...: host mode, already inside `unshare --net`.
inner_netns() {
    local n="$1" txq="$2" stats="$3"
    shift 4
    export VCAN_MODE=host
    setup_ifaces "$n" "$txq" || { warn "ERROR: could not create the vcan interfaces"; exit "$EX_HARNESS"; }
    local rc=0
    "$@" </dev/null || rc=$?
    if [[ "$stats" == 1 ]]; then print_stats >&2; fi
    exit "$rc"
}

# The guest's RTC gives whole seconds only. The host's clock is the mtime the host's 9p
# server gives a file the guest creates (in microseconds; bash builtins only around it).
# Round 1 sets the clock; round 2 measures the residual, which is the latency of
# `date -s` itself, and sets it again with that latency added in advance.
sync_clock() {
    local f="$1" i g0 g1 m d t
    for i in 1 2; do
        g0="${EPOCHREALTIME/[.,]/}"
        : >"$f"
        g1="${EPOCHREALTIME/[.,]/}"
        m="$(stat -c %.6Y "$f")" || return 1
        m="${m/[.,]/}"
        d=$((m - (g0 + g1) / 2))
        ((i == 2)) && d=$((2 * d))
        t="${EPOCHREALTIME/[.,]/}"
        t=$((t + d))
        date -s "@$((t / 1000000)).$(printf '%06d' $((t % 1000000)))" >/dev/null || return 1
    done
}

# __guest CTL: VM mode, inside the chroot (host's bash, empty environment).
inner_guest() {
    local ctl="$1"
    # shellcheck disable=SC1091
    source "$ctl/env.sh"
    # shellcheck disable=SC1091
    source "$ctl/job.sh"   # JOB_IFACES JOB_TXQ JOB_STATS JOB_CWD JOB_HOSTNAME JOB_CMD=(...)
    export VCAN_MODE=vm
    local err="$ctl/stderr" out="$ctl/stdout"
    # Messages of this shell (e.g. "Illegal instruction" for COMMAND) go with COMMAND's.
    exec 2>>"$err"
    sync_clock "$ctl/clock" 2>/dev/null || true
    hostname "$JOB_HOSTNAME" 2>/dev/null || true
    if ! setup_ifaces "$JOB_IFACES" "$JOB_TXQ" 2>>"$err"; then
        echo "$PROG: ERROR: could not create the vcan interfaces in the VM" >>"$err"
        echo "$EX_HARNESS" >"$ctl/rc"
        return 0
    fi
    if ! cd "$JOB_CWD" 2>>"$err"; then
        echo "$PROG: ERROR: working directory $JOB_CWD does not exist in the VM" >>"$err"
        echo "$EX_HARNESS" >"$ctl/rc"
        return 0
    fi
    cut -d' ' -f1 /proc/uptime >"$ctl/started"
    local rc=0
    "${JOB_CMD[@]}" </dev/null >>"$out" 2>>"$err" || rc=$?
    cut -d' ' -f1 /proc/uptime >"$ctl/finished"
    if [[ "$JOB_STATS" == 1 ]]; then print_stats >>"$err" 2>&1; fi
    echo "$rc" >"$ctl/rc.tmp" && mv -f "$ctl/rc.tmp" "$ctl/rc"
}

case "${1:-}" in
    __netns) shift; inner_netns "$@" ;;
    __guest) shift; inner_guest "$@"; exit 0 ;;
esac

# ----------------------------------------------------------------------------------
# Options
IFACES=1
TIMEOUT=600
TXQ=1000
OUT=""
RW_DIRS=()
RW_REPO=1
MODE="${VCAN_RUN_MODE:-auto}"
STATS=0
VERBOSE="${VCAN_RUN_VERBOSE:-0}"

is_uint() { [[ "$1" =~ ^[0-9]+$ ]]; }
while [[ $# -gt 0 ]]; do
    case "$1" in
        --ifaces) [[ $# -ge 2 ]] || die "--ifaces needs a value"; IFACES="$2"; shift 2 ;;
        --ifaces=*) IFACES="${1#*=}"; shift ;;
        --timeout) [[ $# -ge 2 ]] || die "--timeout needs a value"; TIMEOUT="$2"; shift 2 ;;
        --timeout=*) TIMEOUT="${1#*=}"; shift ;;
        --txqueuelen) [[ $# -ge 2 ]] || die "--txqueuelen needs a value"; TXQ="$2"; shift 2 ;;
        --txqueuelen=*) TXQ="${1#*=}"; shift ;;
        --out) [[ $# -ge 2 ]] || die "--out needs a value"; OUT="$2"; shift 2 ;;
        --out=*) OUT="${1#*=}"; shift ;;
        --rw) [[ $# -ge 2 ]] || die "--rw needs a value"; RW_DIRS+=("$2"); shift 2 ;;
        --rw=*) RW_DIRS+=("${1#*=}"); shift ;;
        --ro-repo) RW_REPO=0; shift ;;
        --mode) [[ $# -ge 2 ]] || die "--mode needs a value"; MODE="$2"; shift 2 ;;
        --mode=*) MODE="${1#*=}"; shift ;;
        --stats) STATS=1; shift ;;
        -v|--verbose) VERBOSE=1; shift ;;
        -h|--help) usage; exit 0 ;;
        --) shift; break ;;
        *) usage >&2; die "unknown option '$1' (COMMAND goes after --)" ;;
    esac
done
[[ $# -ge 1 ]] || { usage >&2; die "no COMMAND given"; }
is_uint "$IFACES" && ((IFACES >= 0 && IFACES <= 64)) || die "--ifaces must be 0..64"
is_uint "$TIMEOUT" && ((TIMEOUT > 0)) || die "--timeout must be a positive number of seconds"
is_uint "$TXQ" || die "--txqueuelen must be a non-negative integer"
case "$MODE" in auto|host|vm) ;; *) die "--mode must be auto, host or vm" ;; esac
CMD=("$@")

if [[ -n "$OUT" ]]; then
    mkdir -p -- "$OUT" || die "cannot create --out $OUT"
    OUT="$(cd "$OUT" && pwd -P)"
    export VCAN_OUT="$OUT"
fi

T0="$(date +%s.%N)"
elapsed() { awk -v a="$T0" -v b="$(date +%s.%N)" 'BEGIN { printf "%.2f", b - a }'; }

# ----------------------------------------------------------------------------------
# Host mode
host_supports_vcan() {
    [[ $EUID -eq 0 ]] || return 1
    command -v unshare >/dev/null && command -v ip >/dev/null || return 1
    modprobe -q -a can can_raw can_bcm can_gw vcan >/dev/null 2>&1 || true
    # A vcan in a throw-away namespace, and the raw and BCM protocols registered.
    unshare --net -- ip link add dev vcan0 type vcan >/dev/null 2>&1 || return 1
    grep -q '^CAN_RAW ' /proc/net/protocols && grep -q '^CAN_BCM ' /proc/net/protocols
}

run_host() {
    say "mode host: vcan in a private network namespace (unshare --net)"
    local rc=0
    timeout -k 10 "$TIMEOUT" unshare --net -- bash "$SELF" __netns "$IFACES" "$TXQ" "$STATS" -- "${CMD[@]}" || rc=$?
    if [[ $rc -eq 124 ]] && awk -v e="$(elapsed)" -v t="$TIMEOUT" 'BEGIN { exit !(e >= t) }'; then
        warn "TIMEOUT: COMMAND did not finish within ${TIMEOUT} s and was killed: ${CMD[*]}"
        exit "$EX_TIMEOUT"
    fi
    say "done in $(elapsed) s, exit status $rc"
    exit "$rc"
}

# ----------------------------------------------------------------------------------
# VM mode
VMDIR="${VCAN_VM_DIR:-$REPO/build/vm}"
MSIZE=512000
# Modules the initramfs loads (dependencies are added and ordered automatically).
WANT_MODULES=(virtio_pci 9p 9pnet_virtio overlay virtio_rng can can_raw can_bcm can_gw vcan)

pick_kernel() {
    if [[ -n "${VCAN_KERNEL:-}" ]]; then
        [[ -r "$VCAN_KERNEL" ]] || die "VCAN_KERNEL=$VCAN_KERNEL is not readable"
        KERNEL="$VCAN_KERNEL"
    else
        KERNEL=""
        local k v
        for k in $(ls -1 /boot/vmlinuz-* 2>/dev/null | sort -V -r); do
            v="${k#/boot/vmlinuz-}"
            if [[ -r "$k" && -d "/lib/modules/$v/kernel" ]]; then KERNEL="$k"; break; fi
        done
        [[ -n "$KERNEL" ]] || die "no readable /boot/vmlinuz-* with /lib/modules (install linux-image-amd64: tools/setup/deps.sh)"
    fi
    KVER="${KERNEL##*/vmlinuz-}"
    [[ -d "/lib/modules/$KVER" ]] || die "no /lib/modules/$KVER for kernel $KERNEL"
}

# The guest's /init (busybox sh). Its text is part of the initramfs cache key.
guest_init() {
    cat <<'INIT'
#!/bin/busybox sh
# Generated by tools/vcan/vcan_run.sh. Mount the host's root (9p) under an overlay,
# chroot into it and run `vcan_run.sh __guest`, then power off.
/bin/busybox --install -s /bin
export PATH=/bin
mount -t proc proc /proc
mount -t sysfs sysfs /sys
mount -t devtmpfs devtmpfs /dev
exec </dev/null >/dev/console 2>&1
log() { echo "vcan-init: $*"; }
fail() {
    log "ERROR: $*"
    [ -w /ctl ] && echo "$*" >>/ctl/init_error
    sync; poweroff -f; sleep 10
}
while read -r m; do
    insmod "/modules/$m.ko" || fail "insmod $m failed"
done </modules/order
O=trans=virtio,version=9p2000.L,msize=@MSIZE@
mkdir -p /ctl /lower /ovl /host
mount -t 9p -o $O,cache=none vcanctl /ctl || fail "mount of the control share failed"
mount -t 9p -o $O,ro,cache=loose hostroot /lower || fail "mount of the host root failed"
mount -t tmpfs -o mode=755 tmpfs /ovl && mkdir -p /ovl/upper /ovl/work
if mount -t overlay -o lowerdir=/lower,upperdir=/ovl/upper,workdir=/ovl/work overlay /host; then
    root=overlay
else
    log "overlay failed; the host root is read-only, tmpfs on /tmp and /var/tmp"
    mount --bind /lower /host
    root=ro
fi
while read -r tag path; do
    [ -n "$tag" ] || continue
    mount -t 9p -o $O,cache=$(cat /ctl/rw_cache) "$tag" "/host$path" || fail "mount of $path ($tag) failed"
done </ctl/mounts
mount -t proc proc /host/proc
mount -t sysfs sysfs /host/sys
mount -t devtmpfs devtmpfs /host/dev
mkdir -p /host/dev/pts /host/dev/shm
mount -t devpts -o ptmxmode=0666,mode=620 devpts /host/dev/pts
mount -t tmpfs -o mode=1777 tmpfs /host/dev/shm
mount -t tmpfs -o mode=755 tmpfs /host/run
if [ "$root" = ro ]; then
    mount -t tmpfs -o mode=1777 tmpfs /host/tmp
    mount -t tmpfs -o mode=1777 tmpfs /host/var/tmp
fi
mkdir -p /host/run/vcan && mount --bind /ctl /host/run/vcan || fail "bind of the control share failed"
echo "$root" >/ctl/root_mode
self="$(cat /ctl/self)"
chroot /host /usr/bin/env -i /bin/bash "$self" __guest /run/vcan || log "__guest failed ($?)"
sync
poweroff -f
sleep 10
INIT
}

mod_file() {   # NAME -> path of its .ko[.xz|.zst|.gz] for $KVER, or "(builtin)"
    modinfo -k "$KVER" -n "$1" 2>/dev/null
}

# Print the module files in load order (dependencies first), one per line.
resolve_modules() {
    local -A seen=()
    local -a order=()
    visit() {
        local name="$1" f dep deps
        name="${name//-/_}"
        [[ -n "${seen[$name]:-}" ]] && return 0
        seen[$name]=1
        f="$(mod_file "$name")" || die "module $name not found for kernel $KVER"
        [[ -n "$f" ]] || die "module $name not found for kernel $KVER"
        [[ "$f" == "(builtin)" ]] && return 0
        deps="$(modinfo -F depends "$f")"
        for dep in ${deps//,/ }; do visit "$dep"; done
        order+=("$f")
    }
    local m
    for m in "${WANT_MODULES[@]}"; do visit "$m"; done
    printf '%s\n' "${order[@]}"
}

build_initramfs() {
    command -v modinfo >/dev/null || die "modinfo not found (package kmod: tools/setup/deps.sh)"
    local bb
    bb="$(command -v busybox || true)"
    [[ -x /bin/busybox ]] && bb=/bin/busybox
    [[ -n "$bb" ]] || die "busybox not found (package busybox-static: tools/setup/deps.sh)"
    local lddout
    lddout="$(ldd "$bb" 2>&1 || true)"
    [[ "$lddout" == *"not a dynamic executable"* ]] ||
        die "$bb is not statically linked (install busybox-static)"
    local mods init key
    mods="$(resolve_modules)"
    init="$(guest_init | sed "s/@MSIZE@/$MSIZE/")"
    key="$( { echo "$KVER"; echo "$mods"; echo "$init"; sha256sum "$bb"; } | sha256sum | cut -c1-12)"
    INITRD="$VMDIR/initramfs-$KVER-$key.cpio"
    [[ -s "$INITRD" ]] && return 0

    say "building $INITRD"
    local t f name
    t="$(mktemp -d "$VMDIR/.initramfs-build.XXXXXX")"
    mkdir -p "$t/root/bin" "$t/root/modules" "$t/root/proc" "$t/root/sys" "$t/root/dev"
    cp "$bb" "$t/root/bin/busybox"
    : >"$t/root/modules/order"
    while read -r f; do
        name="$(basename "$f")"
        case "$f" in
            *.ko.xz) name="${name%.ko.xz}"; xz -dc "$f" >"$t/root/modules/$name.ko" ;;
            *.ko.zst) name="${name%.ko.zst}"; zstd -qdc "$f" >"$t/root/modules/$name.ko" ;;
            *.ko.gz) name="${name%.ko.gz}"; gzip -dc "$f" >"$t/root/modules/$name.ko" ;;
            *.ko) name="${name%.ko}"; cp "$f" "$t/root/modules/$name.ko" ;;
            *) rm -rf "$t"; die "unexpected module file $f" ;;
        esac || { rm -rf "$t"; die "could not unpack $f"; }
        echo "$name" >>"$t/root/modules/order"
    done <<<"$mods"
    printf '%s\n' "$init" >"$t/root/init"
    chmod 755 "$t/root/init"
    # busybox's cpio: no dependency on the cpio package. Our paths have no newlines.
    (cd "$t/root" && find . | LC_ALL=C sort | "$bb" cpio -o -H newc 2>/dev/null) >"$t/initramfs.cpio" ||
        { rm -rf "$t"; die "cpio failed"; }
    # The rename is atomic (concurrent builds are fine); images of older script
    # versions for this kernel go.
    mv -f "$t/initramfs.cpio" "$INITRD"
    for f in "$VMDIR/initramfs-$KVER-"*.cpio; do
        [[ "$f" == "$INITRD" ]] || rm -f -- "$f"
    done
    rm -rf "$t"
}

# Remove share dirs left by runs that were killed (their pid is gone).
clean_stale_shares() {
    local d pid
    # Inside a harness run the pids are another machine's (or namespace's): leave them.
    [[ -z "${VCAN_MODE:-}" ]] || return 0
    for d in "$VMDIR"/share-*; do
        [[ -d "$d" ]] || continue
        pid="${d##*/share-}"; pid="${pid%%-*}"
        is_uint "$pid" || continue
        kill -0 "$pid" 2>/dev/null || rm -rf -- "$d"
    done
    find "$VMDIR" -maxdepth 1 -name '.initramfs-build.*' -mmin +30 -exec rm -rf -- {} + 2>/dev/null || true
}

qemu_path_arg() { printf '%s' "${1//,/,,}"; }   # QEMU doubles commas in option values

QPID=""
CTL=""
cleanup_vm() {
    if [[ -n "$QPID" ]] && kill -0 "$QPID" 2>/dev/null; then
        kill "$QPID" 2>/dev/null || true
        wait "$QPID" 2>/dev/null || true
    fi
    jobs -p | xargs -r kill 2>/dev/null || true
    if [[ -n "$CTL" && "${VCAN_KEEP:-0}" != 1 ]]; then rm -rf -- "$CTL"; fi
}

run_vm() {
    local qemu
    qemu="$(command -v qemu-system-x86_64 || true)"
    [[ -n "$qemu" ]] || die "the host kernel has no vcan and qemu-system-x86_64 is missing (tools/setup/deps.sh)"
    mkdir -p "$VMDIR" || die "cannot create $VMDIR (set VCAN_VM_DIR)"
    VMDIR="$(cd "$VMDIR" && pwd -P)"
    pick_kernel
    build_initramfs
    clean_stale_shares

    CTL="$(mktemp -d "$VMDIR/share-$$-XXXXXX")"
    trap cleanup_vm EXIT
    trap 'warn "interrupted"; exit 130' INT TERM HUP

    # The job: environment, command, working directory, writable mounts.
    local v skip=" PWD OLDPWD SHLVL _ BASHOPTS SHELLOPTS BASH_VERSINFO EUID PPID UID "
    {
        for v in $(compgen -e); do
            [[ "$skip" == *" $v "* ]] && continue
            printf 'export %s=%q\n' "$v" "${!v}"
        done
    } >"$CTL/env.sh"
    {
        printf 'JOB_IFACES=%q\nJOB_TXQ=%q\nJOB_STATS=%q\n' "$IFACES" "$TXQ" "$STATS"
        printf 'JOB_CWD=%q\nJOB_HOSTNAME=%q\n' "$(pwd -P)" "$(hostname 2>/dev/null || echo vcan-vm)"
        printf 'JOB_CMD=('; printf '%q ' "${CMD[@]}"; printf ')\n'
    } >"$CTL/job.sh"
    printf '%s\n' "$SELF" >"$CTL/self"
    printf '%s\n' "${VCAN_VM_RW_CACHE:-loose}" >"$CTL/rw_cache"
    : >"$CTL/stdout"; : >"$CTL/stderr"

    # Writable host dirs, parents before children; a dir inside another one is covered.
    local -a rw=() virtfs=() sorted=()
    local d p covered i=0
    [[ $RW_REPO == 1 ]] && rw+=("$REPO")
    [[ -n "$OUT" ]] && rw+=("$OUT")
    for d in "${RW_DIRS[@]+"${RW_DIRS[@]}"}"; do
        [[ -d "$d" ]] || die "--rw $d: no such directory"
        rw+=("$(cd "$d" && pwd -P)")
    done
    : >"$CTL/mounts"
    if [[ ${#rw[@]} -gt 0 ]]; then
        mapfile -t sorted < <(printf '%s\n' "${rw[@]}" | sort -u | awk '{ print length($0) "\t" $0 }' | sort -s -n -k1,1 | cut -f2-)
        local -a done_dirs=()
        for d in "${sorted[@]}"; do
            [[ "$d" == / ]] && die "--rw / is not supported"
            [[ "$d" == *$'\n'* ]] && die "directory names with newlines are not supported"
            covered=0
            for p in "${done_dirs[@]+"${done_dirs[@]}"}"; do
                [[ "$d" == "$p" || "$d" == "$p"/* ]] && covered=1
            done
            [[ $covered == 1 ]] && continue
            done_dirs+=("$d")
            virtfs+=(-virtfs "local,path=$(qemu_path_arg "$d"),mount_tag=rw$i,security_model=none,multidevs=remap")
            printf 'rw%d %s\n' "$i" "$d" >>"$CTL/mounts"
            i=$((i + 1))
        done
    fi

    local mem="${VCAN_VM_MEM:-1024}" smp="${VCAN_VM_SMP:-2}" accel="${VCAN_VM_ACCEL:-tcg,thread=multi}"
    local -a qargs=(
        -nodefaults -no-user-config -display none -monitor none -no-reboot
        -accel "$accel" -cpu "${VCAN_VM_CPU:-max}" -smp "$smp" -m "$mem"
        -serial "file:$(qemu_path_arg "$CTL/console.log")"
        -kernel "$KERNEL" -initrd "$INITRD"
        -append "console=ttyS0 quiet loglevel=3 panic=-1 rdinit=/init ${VCAN_VM_APPEND:-}"
        -device virtio-rng-pci
        -virtfs "local,path=/,mount_tag=hostroot,security_model=none,readonly=on,multidevs=remap"
        -virtfs "local,path=$(qemu_path_arg "$CTL"),mount_tag=vcanctl,security_model=none,multidevs=remap"
        "${virtfs[@]+"${virtfs[@]}"}"
    )
    # shellcheck disable=SC2206
    [[ -n "${VCAN_VM_QEMU_ARGS:-}" ]] && qargs+=(${VCAN_VM_QEMU_ARGS})
    say "mode vm: kernel $KVER, initramfs $(basename "$INITRD"), share $CTL"
    local tboot
    tboot="$(date +%s.%N)"
    timeout -k 5 "$TIMEOUT" "$qemu" "${qargs[@]}" </dev/null >"$CTL/qemu.log" 2>&1 &
    QPID=$!
    # Stream COMMAND's output while it runs (tail does a last read once QEMU is gone).
    tail -n +1 -s 0.2 -f --pid="$QPID" "$CTL/stdout" &
    local tout=$!
    tail -n +1 -s 0.2 -f --pid="$QPID" "$CTL/stderr" >&2 &
    local terr=$!
    local tcon=""
    if [[ "$VERBOSE" == 1 ]]; then
        : >>"$CTL/console.log"
        tail -n +1 -s 0.5 -f --pid="$QPID" "$CTL/console.log" | sed -u 's/^/[guest] /' >&2 &
        tcon=$!
    fi
    local qrc=0
    wait "$QPID" || qrc=$?
    QPID=""
    wait "$tout" "$terr" $tcon 2>/dev/null || true

    if [[ $qrc -eq 124 || $qrc -eq 137 ]]; then
        if [[ -f "$CTL/started" ]]; then
            warn "TIMEOUT: COMMAND did not finish within ${TIMEOUT} s; QEMU was killed: ${CMD[*]}"
        else
            warn "TIMEOUT: the VM did not start COMMAND within ${TIMEOUT} s; QEMU was killed"
            tail -n 20 "$CTL/console.log" 2>/dev/null | sed 's/^/[guest] /' >&2 || true
        fi
        exit "$EX_TIMEOUT"
    fi
    if [[ ! -f "$CTL/rc" ]]; then
        warn "ERROR: the VM ended without an exit status for COMMAND (QEMU status $qrc)"
        [[ -s "$CTL/init_error" ]] && sed 's/^/[init] /' "$CTL/init_error" >&2
        [[ -s "$CTL/qemu.log" ]] && sed 's/^/[qemu] /' "$CTL/qemu.log" >&2
        tail -n 30 "$CTL/console.log" 2>/dev/null | sed 's/^/[guest] /' >&2 || true
        exit "$EX_HARNESS"
    fi
    local rc
    rc="$(cat "$CTL/rc")"
    is_uint "$rc" || rc="$EX_HARNESS"
    if [[ "$VERBOSE" == 1 ]]; then
        local boot="?" cmdt="?"
        [[ -f "$CTL/started" ]] && boot="$(awk -v a="$tboot" -v b="$(stat -c %.9Y "$CTL/started")" 'BEGIN { printf "%.2f", b - a }')"
        [[ -f "$CTL/finished" ]] && cmdt="$(awk -v a="$(cat "$CTL/started")" -v b="$(cat "$CTL/finished")" 'BEGIN { printf "%.2f", b - a }')"
        say "root: $(cat "$CTL/root_mode" 2>/dev/null || echo ?); QEMU start to COMMAND start ${boot} s (guest uptime $(cat "$CTL/started" 2>/dev/null || echo ?) s), COMMAND ${cmdt} s, total $(elapsed) s, exit status $rc"
    fi
    [[ -n "$OUT" ]] && say "VCAN_OUT: $OUT"
    exit "$rc"
}

# ----------------------------------------------------------------------------------
case "$MODE" in
    host)
        host_supports_vcan || die "--mode host: this host cannot create vcan interfaces (needs root, unshare and a kernel with CAN/vcan)"
        run_host ;;
    vm) run_vm ;;
    auto)
        if host_supports_vcan; then run_host; else
            say "the host kernel cannot create vcan interfaces: using QEMU"
            run_vm
        fi ;;
esac
