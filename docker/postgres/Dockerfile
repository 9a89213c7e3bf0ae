# PostgreSQL for docker/compose.cluster.yaml: Debian's own `postgresql` package (the server
# Debian maintains and patches), on a base debootstrapped with it, so the build needs no image
# registry and no network. Build it with `docker/build.sh --postgres` (or
# `make postgres-image`), which makes the base sigmaq-postgres-base:local first.
#
# The entry point creates the cluster, the user POSTGRES_USER with POSTGRES_PASSWORD and the
# database POSTGRES_DB on the first start (an empty volume), then runs the server in the
# foreground on 0.0.0.0:5432 with password (SCRAM) authentication for every TCP client.

ARG BASE_IMAGE=sigmaq-postgres-base:local
FROM ${BASE_IMAGE}

ENV PGDATA=/var/lib/postgresql/data \
    POSTGRES_USER=postgres \
    POSTGRES_DB=postgres

COPY entrypoint.sh /usr/local/bin/sigmaq-postgres

# The data directory belongs to Debian's postgres user, which the server runs as: PostgreSQL
# refuses to run as root. A new named volume takes this owner from the image.
RUN chmod 0755 /usr/local/bin/sigmaq-postgres \
    && mkdir -p "$PGDATA" /run/postgresql \
    && chown postgres:postgres "$PGDATA" /run/postgresql \
    && chmod 0700 "$PGDATA"

VOLUME ["/var/lib/postgresql/data"]
# By name: Debian's package allocates the uid when the base is debootstrapped.
# hadolint ignore=DL3066
USER postgres
EXPOSE 5432

# Fast shutdown on SIGINT (SIGTERM waits for every client to disconnect).
STOPSIGNAL SIGINT
HEALTHCHECK --interval=5s --timeout=5s --start-period=30s --retries=5 \
    CMD ["sigmaq-postgres", "ready"]

ENTRYPOINT ["sigmaq-postgres"]
CMD ["serve"]
