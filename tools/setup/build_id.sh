#!/bin/bash
# build_id.sh FILE... < CONTEXT: the identity of a build of the scara-mtp libraries
# (lib/core/scara_version.h): the first 16 hex digits of the SHA-256 over CONTEXT (the
# compiler's version, the flags, the external libraries' versions: one per line, as the
# Makefile gives them) and over each FILE's name, size and content, in the order given.
# The same inputs give the same identity on any machine; a change of any byte gives another.
set -euo pipefail
{
    cat
    for f in "$@"; do
        printf '%s\0%s\0' "$f" "$(wc -c < "$f")"
        cat "$f"
    done
} | sha256sum | cut -c1-16
