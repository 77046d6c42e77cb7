#!/usr/bin/env bash
# Set up a Debian 12 (bookworm) machine for scara-mtp: Debian packages, the Unity
# test framework (from Debian's `cjson` source package) and the project virtualenv.
#
# Idempotent: every step checks first and does nothing when its result is present,
# so a rerun on a ready machine takes about a second. Installing needs root.
#
# Environment:
#   UNITY_DIR=DIR    use an existing Unity checkout (must contain src/unity.c)
#   DEPS_VERBOSE=1   stream apt's output instead of keeping it in a log
#
# See shared/notes/dependencies.md for where each dependency comes from.
set -euo pipefail
set -o errtrace   # the ERR trap below also fires inside functions

SCRIPT_DIR="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd -P)"
REPO="$(cd "$SCRIPT_DIR/../.." && pwd -P)"

APT_PACKAGES=(
    build-essential make pkg-config
    libnlopt-dev libsundials-dev libcjson-dev
    gcc-arm-none-eabi libnewlib-arm-none-eabi
    python3 python3-venv python3-dev
    clang clang-format libclang-rt-14-dev valgrind
    can-utils qemu-system-x86 qemu-system-arm linux-image-amd64 busybox-static kmod iproute2
)
# pip name -> import name: numpy pytest python-can(can) cantools matplotlib scipy wheel (make install;
# also setuptools 66 builds the editable scara_mtp with it); for the Python binding
# (tools/scara_mtp): cffi, dask[distributed](dask, distributed), pyarrow, bokeh (the Dask
# dashboard), tqdm
PIP_PACKAGES=(numpy pytest python-can cantools matplotlib scipy wheel cffi "dask[distributed]" pyarrow bokeh tqdm)
PIP_IMPORTS="numpy, pytest, can, cantools, matplotlib, scipy, wheel, cffi, dask, distributed, pyarrow, bokeh, tqdm"

CJSON_ORIG="cjson_1.7.15.orig.tar.gz"
CJSON_ORIG_SHA256="5308fd4bd90cef7aa060558514de6a1a4a0819974a26e6ed13973c5f624c24b2"
CJSON_UNITY_MEMBER="cJSON-1.7.15/tests/unity"
SRC_LIST="/etc/apt/sources.list.d/scara-mtp-src.sources"
DEFAULT_URI="http://deb.debian.org/debian"
DEFAULT_KEYRING="/usr/share/keyrings/debian-archive-keyring.gpg"

UNITY_TARGET="$REPO/build/deps/unity"
VENV="$REPO/.venv"
SYS_PYTHON="/usr/bin/python3"

export DEBIAN_FRONTEND=noninteractive
export PIP_DISABLE_PIP_VERSION_CHECK=1
unset PYTHONHOME

# ---------------------------------------------------------------- helpers
TMP_PATHS=()
cleanup() {
    local p
    for p in "${TMP_PATHS[@]+"${TMP_PATHS[@]}"}"; do rm -rf -- "$p"; done
}
trap cleanup EXIT
trap 'echo "deps: FAILED: command \"$BASH_COMMAND\" exited with status $? (line $LINENO)" >&2' ERR

say() { echo "deps: $*"; }
die() { echo "deps: ERROR: $*" >&2; exit 1; }

need_root() {
    [[ $EUID -eq 0 ]] || die "$1 needs root (run: sudo $0)"
}

# run_logged DESCRIPTION CMD...: run CMD with its output kept in a log; on failure
# show the log's tail and stop. DEPS_VERBOSE=1 streams the output instead.
run_logged() {
    local desc="$1"; shift
    if [[ "${DEPS_VERBOSE:-0}" == 1 ]]; then
        "$@" || die "$desc failed"
        return 0
    fi
    local log
    log="$(mktemp "${TMPDIR:-/tmp}/scara-deps.XXXXXX.log")"
    TMP_PATHS+=("$log")
    if ! "$@" >"$log" 2>&1; then
        echo "deps: ---- last lines of output of: $*" >&2
        tail -n 40 "$log" >&2
        die "$desc failed"
    fi
}

APT_UPDATED=0
apt_update_once() {
    [[ $APT_UPDATED -eq 1 ]] && return 0
    need_root "apt-get update"
    run_logged "apt-get update" apt-get update
    APT_UPDATED=1
}

pkg_installed() {
    local status
    status="$(dpkg-query -W -f='${Status}' "$1" 2>/dev/null)" || return 1
    [[ "$status" == *" ok installed"* ]]
}

# Print the deb-src stanza for bookworm main, using the URIs and Signed-By of the
# `deb` bookworm main entry in debian.sources (deb822), else of a one-line entry in
# sources.list, else Debian's default mirror and archive keyring.
deb_src_stanza() {
    local parsed="" uris="" signed=""
    if [[ -r /etc/apt/sources.list.d/debian.sources ]]; then
        # Output: line 1 = URIs value; following lines = the Signed-By field verbatim
        # (it may be a multi-line inline key).
        parsed="$(awk '
            function trim(s) { gsub(/[ \t]+/, " ", s); sub(/^ /, "", s); sub(/ $/, "", s); return s }
            function has(list, word) { return (" " list " ") ~ (" " word " ") }
            function flush() {
                if (!done && uris != "" && has(types, "deb") && has(suites, "bookworm") &&
                    has(comps, "main") && tolower(enabled) != "no") {
                    print uris; if (signed != "") print signed; done = 1
                }
                types = suites = comps = uris = signed = enabled = cur = ""
            }
            /^#/ { next }
            /^[ \t]*$/ { flush(); next }
            /^[ \t]/ {
                if (cur == "signed-by") signed = signed "\n" $0
                else if (cur == "uris") uris = trim(uris " " $0)
                else if (cur == "suites") suites = trim(suites " " $0)
                else if (cur == "components") comps = trim(comps " " $0)
                else if (cur == "types") types = trim(types " " $0)
                next
            }
            {
                i = index($0, ":"); if (i == 0) next
                cur = tolower(trim(substr($0, 1, i - 1))); val = trim(substr($0, i + 1))
                if (cur == "types") types = val
                else if (cur == "uris") uris = val
                else if (cur == "suites") suites = val
                else if (cur == "components") comps = val
                else if (cur == "enabled") enabled = val
                else if (cur == "signed-by") signed = "Signed-By:" (val != "" ? " " val : "")
            }
            END { flush() }
        ' /etc/apt/sources.list.d/debian.sources)"
    fi
    if [[ -z "$parsed" && -r /etc/apt/sources.list ]]; then
        # deb [opt=val ...] URI bookworm comp...
        parsed="$(awk '
            $1 != "deb" { next }
            {
                opts = ""; n = 2
                if ($2 ~ /^\[/) {
                    while (n <= NF) { opts = opts " " $n; if ($n ~ /\]$/) { n++; break } n++ }
                }
                uri = $(n); suite = $(n + 1); main = 0
                for (k = n + 2; k <= NF; k++) if ($k == "main") main = 1
                if (suite == "bookworm" && main) {
                    print uri
                    if (match(opts, /signed-by=[^] ]+/)) print "Signed-By: " substr(opts, RSTART + 10, RLENGTH - 10)
                    exit
                }
            }
        ' /etc/apt/sources.list)"
    fi
    if [[ -n "$parsed" ]]; then
        uris="$(head -n 1 <<<"$parsed")"
        signed="$(tail -n +2 <<<"$parsed")"
    fi
    [[ -n "$uris" ]] || uris="$DEFAULT_URI"
    if [[ -z "$signed" && -r "$DEFAULT_KEYRING" ]]; then
        signed="Signed-By: $DEFAULT_KEYRING"
    fi
    printf '%s\n' "# Written by scara-mtp tools/setup/deps.sh: Debian sources (for the cjson" \
        "# source package, which carries the Unity test framework)." \
        "Types: deb-src" "URIs: $uris" "Suites: bookworm" "Components: main"
    [[ -z "$signed" ]] || printf '%s\n' "$signed"
}

# Write $SRC_LIST if it is missing or differs; returns 0 if it changed.
ensure_deb_src() {
    local want
    want="$(deb_src_stanza)"
    if [[ -f "$SRC_LIST" && "$(cat "$SRC_LIST")" == "$want" ]]; then
        return 1
    fi
    need_root "adding a deb-src entry ($SRC_LIST)"
    local tmp
    tmp="$(mktemp "$SRC_LIST.XXXXXX")"
    TMP_PATHS+=("$tmp")
    printf '%s\n' "$want" >"$tmp"
    chmod 644 "$tmp"
    mv -f "$tmp" "$SRC_LIST"
    return 0
}

# ---------------------------------------------------------------- what is needed
MISSING=()
for p in "${APT_PACKAGES[@]}"; do
    pkg_installed "$p" || MISSING+=("$p")
done

UNITY_PATH=""
NEED_UNITY=0
if [[ -n "${UNITY_DIR:-}" ]]; then
    if [[ -f "$UNITY_DIR/src/unity.c" ]]; then
        UNITY_PATH="$(cd "$UNITY_DIR" && pwd -P)"
    else
        echo "deps: warning: UNITY_DIR=$UNITY_DIR has no src/unity.c; using $UNITY_TARGET" >&2
    fi
fi
if [[ -z "$UNITY_PATH" ]]; then
    UNITY_PATH="$UNITY_TARGET"
    [[ -f "$UNITY_TARGET/src/unity.c" ]] || NEED_UNITY=1
fi

# The deb-src entry goes in before the (single) apt-get update.
if [[ $NEED_UNITY -eq 1 ]]; then
    if ensure_deb_src; then
        say "deb-src entry written: $SRC_LIST"
    fi
fi

# ---------------------------------------------------------------- 1. apt packages
if [[ ${#MISSING[@]} -eq 0 ]]; then
    say "apt packages present"
else
    need_root "installing ${MISSING[*]}"
    say "installing apt packages: ${MISSING[*]}"
    apt_update_once
    run_logged "apt-get install" apt-get install -y --no-install-recommends "${MISSING[@]}"
    for p in "${MISSING[@]}"; do
        pkg_installed "$p" || die "package $p is still not installed after apt-get install"
    done
    say "apt packages installed"
fi

# ---------------------------------------------------------------- 2. Unity
if [[ $NEED_UNITY -eq 0 ]]; then
    say "unity present: $UNITY_PATH"
else
    say "fetching unity from Debian's cjson source package"
    apt_update_once
    dl="$(mktemp -d "${TMPDIR:-/tmp}/scara-cjson-src.XXXXXX")"
    TMP_PATHS+=("$dl")
    # Root downloads without apt's _apt sandbox here: the temp dir is root-only.
    cd "$dl"
    run_logged "apt-get source --download-only cjson" \
        apt-get source --download-only -o APT::Sandbox::User=root cjson
    cd "$REPO"
    orig="$dl/$CJSON_ORIG"
    [[ -f "$orig" ]] || die "apt-get source cjson did not give $CJSON_ORIG (got: $(ls "$dl" | tr '\n' ' '))"
    sum="$(sha256sum "$orig" | cut -d' ' -f1)"
    [[ "$sum" == "$CJSON_ORIG_SHA256" ]] ||
        die "sha256 of $CJSON_ORIG is $sum, expected $CJSON_ORIG_SHA256: refusing to use it"

    mkdir -p "$(dirname "$UNITY_TARGET")"
    xt="$(mktemp -d "$(dirname "$UNITY_TARGET")/.unity.tmp.XXXXXX")"
    TMP_PATHS+=("$xt")
    tar -xzf "$orig" -C "$xt" --no-same-owner "$CJSON_UNITY_MEMBER" ||
        die "could not extract $CJSON_UNITY_MEMBER from $CJSON_ORIG"
    for f in src/unity.c src/unity.h src/unity_internals.h examples/unity_config.h; do
        [[ -f "$xt/$CJSON_UNITY_MEMBER/$f" ]] || die "$CJSON_ORIG has no $CJSON_UNITY_MEMBER/$f"
    done
    chmod 755 "$xt/$CJSON_UNITY_MEMBER"
    rm -rf -- "$UNITY_TARGET"   # an incomplete earlier copy (no src/unity.c)
    mv -T "$xt/$CJSON_UNITY_MEMBER" "$UNITY_TARGET"
    say "unity fetched: $UNITY_PATH (Unity $(head -n 1 "$UNITY_TARGET/release/version.info" 2>/dev/null || echo '?'))"
fi

# ---------------------------------------------------------------- 3. virtualenv
VPY="$VENV/bin/python"
if [[ -x "$VPY" ]] && "$VPY" -I -c 'import sys' >/dev/null 2>&1; then
    say "venv present: $VENV"
else
    [[ -x "$SYS_PYTHON" ]] || die "$SYS_PYTHON not found (package python3)"
    # --clear: replaces a broken venv (e.g. its python is gone) in place.
    "$SYS_PYTHON" -m venv --clear "$VENV" || die "$SYS_PYTHON -m venv $VENV failed (package python3-venv?)"
    say "venv created: $VENV"
fi

if MPLBACKEND=Agg "$VPY" -I -c "import $PIP_IMPORTS" >/dev/null 2>&1; then
    say "python packages present"
else
    env -u PYTHONPATH "$VPY" -m pip install -q "${PIP_PACKAGES[@]}" ||
        die "pip install ${PIP_PACKAGES[*]} failed"
    MPLBACKEND=Agg "$VPY" -I -c "import $PIP_IMPORTS" ||
        die "python packages installed but 'import $PIP_IMPORTS' still fails"
    say "python packages installed: ${PIP_PACKAGES[*]}"
fi

# The project's own Python packages, editable: reference_py (scara_ref) first, which
# tools/can (scara_can) depends on. Reinstalled when the import fails or pyproject.toml changed.
install_editable() { # DIR IMPORT
    local dir="$1" import="$2" pyproject="$REPO/$1/pyproject.toml"
    local stamp="$VENV/.$2.pyproject.sha256"
    if [[ ! -f "$pyproject" ]]; then
        say "$import: no $dir/pyproject.toml yet, skipped"
        return 0
    fi
    local want_sum have_sum
    want_sum="$(sha256sum "$pyproject" | cut -d' ' -f1)"
    have_sum="$(cat "$stamp" 2>/dev/null || true)"
    if "$VPY" -I -c "import $import" >/dev/null 2>&1 && [[ "$have_sum" == "$want_sum" ]]; then
        say "$import present (editable)"
    else
        env -u PYTHONPATH "$VPY" -m pip install -q -e "$REPO/$dir" ||
            die "pip install -e $dir failed"
        "$VPY" -I -c "import $import" || die "$dir installed but 'import $import' fails"
        echo "$want_sum" >"$stamp"
        say "$import installed (editable, from $dir)"
    fi
}
install_editable reference_py scara_ref
install_editable tools/can scara_can

# tools/identify (scara-identify and its companions), editable like scara_ref
ID_PYPROJECT="$REPO/tools/identify/pyproject.toml"
ID_STAMP="$VENV/.scara_identify.pyproject.sha256"
if [[ -f "$ID_PYPROJECT" ]]; then
    want_sum="$(sha256sum "$ID_PYPROJECT" | cut -d' ' -f1)"
    have_sum="$(cat "$ID_STAMP" 2>/dev/null || true)"
    if "$VPY" -I -c 'import scara_identify' >/dev/null 2>&1 && [[ -x "$VENV/bin/scara-identify" ]] &&
        [[ "$have_sum" == "$want_sum" ]]; then
        say "scara_identify present (editable)"
    else
        env -u PYTHONPATH "$VPY" -m pip install -q -e "$REPO/tools/identify" ||
            die "pip install -e tools/identify failed"
        "$VPY" -I -c 'import scara_identify' ||
            die "tools/identify installed but 'import scara_identify' fails"
        echo "$want_sum" >"$ID_STAMP"
        say "scara_identify installed (editable, from tools/identify)"
    fi
fi

# The Python binding, editable: its extension links build/lib/libscara.so, which its build makes
# (make build/lib/libscara.so); `make py` rebuilds the extension when a header changes.
MTP="$REPO/tools/scara_mtp"
MTP_STAMP="$VENV/.scara_mtp.pyproject.sha256"
if [[ ! -f "$MTP/pyproject.toml" ]]; then
    say "scara_mtp: no tools/scara_mtp/pyproject.toml yet, skipped"
else
    want_sum="$(cat "$MTP/pyproject.toml" "$MTP/setup.py" | sha256sum | cut -d' ' -f1)"
    have_sum="$(cat "$MTP_STAMP" 2>/dev/null || true)"
    if "$VPY" -I -c 'import scara_mtp' >/dev/null 2>&1 && [[ "$have_sum" == "$want_sum" ]]; then
        say "scara_mtp present (editable)"
    else
        run_logged "pip install -e tools/scara_mtp" \
            env -u PYTHONPATH "$VPY" -m pip install -q --no-build-isolation --no-deps -e "$MTP"
        "$VPY" -I -c 'import scara_mtp' ||
            die "tools/scara_mtp installed but 'import scara_mtp' fails"
        echo "$want_sum" >"$MTP_STAMP"
        say "scara_mtp installed (editable, from tools/scara_mtp)"
    fi
fi

# ---------------------------------------------------------------- 4. done
say "ready (unity: $UNITY_PATH, venv: $VENV)"
