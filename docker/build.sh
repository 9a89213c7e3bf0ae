#!/usr/bin/env bash
# Build the SigmaQ images the way an air-gapped plant does: no image registry, and no network
# inside `docker build`.
#
#     docker/build.sh [--offline | --base-only] [TAG]   (TAG: sigmaq:latest; `make image`)
#     docker/build.sh --postgres [TAG]                  (TAG: sigmaq-postgres:latest)
#
# 1. Base image: BASE_IMAGE (default sigmaq-base:local). When that default is missing it
#    is made from Debian's packages: `debootstrap --variant=minbase` of the host's release with
#    python3 and python3-venv, trimmed, then `docker import`. It is kept between builds (remove
#    it with `docker rmi sigmaq-base:local` to rebuild it); debootstrap needs root. Builds
#    that run at the same time make it once: the second waits for the first (flock).
#    --base-only makes it and the PostgreSQL base (below), then stops (.ci/run makes both
#    while the unit tests run).
# 2. Wheelhouse: docker/wheelhouse/ gets a wheel of every runtime dependency, with the `dask`
#    extra (deps/), and the sigmaq wheel (sigmaq/; apart, so that a change to SigmaQ's sources
#    leaves the image's dependency layer cached), built by the host's Python, which must have
#    the base's minor version (the wheels are CPython-version specific). --offline skips this
#    step and uses the wheelhouse as it is, e.g. one carried over from a connected machine.
# 3. Image: docker/Dockerfile on that base, installing from the wheelhouse only. The one image
#    runs the API nodes and the Dask scheduler and workers (docker/compose.cluster.yaml).
#
# --postgres builds the cluster's database image instead: Debian's own `postgresql` package,
# debootstrapped the same way into sigmaq-postgres-base:local (kept like the base), and
# docker/postgres/Dockerfile on it (its entry point creates the database on first start).
#
# Environment: PY (the host Python, default python3), BASE_IMAGE, DEBIAN_SUITE and
# DEBIAN_MIRROR (debootstrap's suite and mirror; default the host's release and the first
# mirror of its apt sources).
set -euo pipefail
cd "$(dirname "$0")/.."

offline=false
base_only=false
postgres=false
case "${1:-}" in
    --offline) offline=true && shift ;;
    --base-only) base_only=true && shift ;;
    --postgres) postgres=true && shift ;;
esac
py="${PY:-python3}"
base="${BASE_IMAGE:-sigmaq-base:local}"
postgres_base=sigmaq-postgres-base:local
if [[ "$postgres" == true ]]; then
    tag="${1:-sigmaq-postgres:latest}"
else
    tag="${1:-sigmaq:latest}"
fi
wheelhouse=docker/wheelhouse

log() { printf 'build.sh: %s\n' "$*" >&2; }

# The mirror of the host's own apt sources for its release, in deb822 or one-line format.
host_mirror() {
    local suite="$1"
    if compgen -G '/etc/apt/sources.list.d/*.sources' > /dev/null; then
        awk -v suite="$suite" '
            /^URIs:/ { uri = $2 }
            /^Suites:/ { for (i = 2; i <= NF; i++) if ($i == suite) found = uri }
            /^$/ { if (found) { print found; exit } uri = "" }
            END { if (found) print found }' /etc/apt/sources.list.d/*.sources | head -n 1
    fi
    if [[ -f /etc/apt/sources.list ]]; then
        awk -v suite="$suite" '$1 == "deb" && $3 == suite { print $2; exit }' /etc/apt/sources.list
    fi
}

# make_base IMAGE PACKAGES: debootstrap the host's release with PACKAGES, import it as IMAGE.
make_base() {
    local image="$1" packages="$2" suite mirror rootfs
    # shellcheck source=/dev/null
    suite="$(. /etc/os-release && echo "${DEBIAN_SUITE:-$VERSION_CODENAME}")"
    mirror="${DEBIAN_MIRROR:-$(host_mirror "$suite" | head -n 1)}"
    rootfs="$(mktemp -d)"
    # The trap would also fire when the caller returns, after rootfs is gone: it clears itself.
    trap 'rm -rf "$rootfs"; trap - RETURN' RETURN
    log "debootstrap $suite ($packages) from ${mirror:-the default mirror} into $rootfs"
    # shellcheck disable=SC2086  # an empty mirror means debootstrap's default
    debootstrap --variant=minbase --include="$packages" "$suite" "$rootfs" $mirror \
        > "$rootfs.log" 2>&1 || { tail -n 20 "$rootfs.log" >&2; rm -f "$rootfs.log"; return 1; }
    rm -f "$rootfs.log"
    # Nothing in the image installs packages or reads docs: drop apt's caches and lists, the
    # documentation and the translations (about half of the root file system). The cluster
    # that postgresql's own set-up creates goes too: the image's entry point makes its own.
    rm -rf "$rootfs"/var/cache/apt/* "$rootfs"/var/lib/apt/lists/* "$rootfs"/usr/share/doc/* \
        "$rootfs"/usr/share/man/* "$rootfs"/usr/share/info/* "$rootfs"/usr/share/locale/* \
        "$rootfs"/var/lib/postgresql/* "$rootfs"/etc/postgresql/*/main
    tar -C "$rootfs" -c . | docker import --change 'ENV LANG=C.UTF-8' - "$image" > /dev/null
}

# ensure_base IMAGE PACKAGES: make IMAGE unless it exists (once, when builds run together).
ensure_base() {
    local image="$1" packages="$2" step=$SECONDS
    docker image inspect "$image" > /dev/null 2>&1 && return 0
    exec 9> "${TMPDIR:-/tmp}/sigmaq-base.lock"
    flock 9
    if ! docker image inspect "$image" > /dev/null 2>&1; then
        make_base "$image" "$packages"
        log "base image $image made in $((SECONDS - step)) s"
    fi
    exec 9>&-
}

minor_of_base() {
    docker run --rm --entrypoint python3 "$base" \
        -c 'import sys; print("%d.%d" % sys.version_info[:2])'
}

start=$SECONDS
if ! docker info > /dev/null 2>&1; then
    log "no Docker engine answers (docker info); start dockerd first"
    exit 1
fi
if [[ "$postgres" == false ]] && ! docker image inspect "$base" > /dev/null 2>&1; then
    if [[ "$base" != sigmaq-base:local ]]; then
        log "base image $base is missing (no registry is assumed; load it or build it first)"
        exit 1
    fi
    ensure_base "$base" python3,python3-venv
fi
if [[ "$postgres" == true || "$base_only" == true ]]; then
    ensure_base "$postgres_base" postgresql
fi
if [[ "$base_only" == true ]]; then
    exit 0
fi
if [[ "$postgres" == true ]]; then
    step=$SECONDS
    docker build --quiet --build-arg "BASE_IMAGE=$postgres_base" -t "$tag" docker/postgres \
        > /dev/null
    log "image $tag built in $((SECONDS - step)) s ($((SECONDS - start)) s in all)"
    exit 0
fi

if [[ "$offline" == false ]]; then
    step=$SECONDS
    want="$(minor_of_base)"
    have="$("$py" -c 'import sys; print("%d.%d" % sys.version_info[:2])')"
    if [[ "$want" != "$have" ]]; then
        log "the base has Python $want but $py is $have: its wheels would not install; set PY"
        exit 1
    fi
    # Emptied first, so that no stale version stays beside the new one: the image installs
    # every dependency wheel. Unchanged wheels come back byte for byte (from pip's cache), so
    # docker's build cache, which ignores modification times, still holds.
    rm -f "$wheelhouse"/deps/*.whl "$wheelhouse"/sigmaq/*.whl
    # SigmaQ's wheel is built from a copy of the sources: setuptools' build/ in the tree can
    # hold a module since deleted. A fixed SOURCE_DATE_EPOCH makes the wheel the same bytes
    # for the same sources, so an unchanged SigmaQ is a cache hit too.
    src="$(mktemp -d)"
    trap 'rm -rf "$src"' EXIT
    cp -r pyproject.toml README.md core service "$src/"
    SOURCE_DATE_EPOCH=315532800 "$py" -m pip wheel --quiet --disable-pip-version-check \
        --wheel-dir "$wheelhouse/deps" "$src[dask]"
    mv "$wheelhouse"/deps/sigmaq-*.whl "$wheelhouse/sigmaq/"
    log "wheelhouse $wheelhouse filled in $((SECONDS - step)) s"
fi

step=$SECONDS
docker build --quiet --build-arg "BASE_IMAGE=$base" -f docker/Dockerfile -t "$tag" . > /dev/null
log "image $tag built in $((SECONDS - step)) s ($((SECONDS - start)) s in all)"
