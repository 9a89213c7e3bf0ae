#!/bin/sh
# The PostgreSQL image's entry point (docker/postgres/Dockerfile):
#   sigmaq-postgres serve   create the cluster on first start, then run the server
#   sigmaq-postgres ready   exit 0 when the server accepts connections (the health check)
set -eu

# Debian installs the server's programs by major version; the image holds one.
bin="$(find /usr/lib/postgresql -mindepth 2 -maxdepth 2 -name bin -type d | sort | tail -n 1)"

if [ "${1:-serve}" = ready ]; then
    exec "$bin/pg_isready" --quiet --host 127.0.0.1 --port 5432
fi

if [ ! -s "$PGDATA/PG_VERSION" ]; then
    : "${POSTGRES_PASSWORD:?set POSTGRES_PASSWORD}"
    pwfile="$(mktemp)"
    printf '%s\n' "$POSTGRES_PASSWORD" > "$pwfile"
    # Trust on the socket only: it lives inside the container and is what this script uses.
    "$bin/initdb" --pgdata="$PGDATA" --username="$POSTGRES_USER" --pwfile="$pwfile" \
        --auth-local=trust --auth-host=scram-sha-256 --encoding=UTF8 --locale=C.UTF-8 \
        > /dev/null
    rm -f "$pwfile"
    printf 'host all all 0.0.0.0/0 scram-sha-256\nhost all all ::/0 scram-sha-256\n' \
        >> "$PGDATA/pg_hba.conf"
    if [ "$POSTGRES_DB" != postgres ]; then
        # On the socket only, so that no client connects before the database exists.
        "$bin/pg_ctl" --pgdata="$PGDATA" --wait --silent \
            -o "-c listen_addresses='' -c unix_socket_directories=/run/postgresql" start
        echo 'CREATE DATABASE :"db" OWNER :"owner";' | "$bin/psql" --quiet --no-psqlrc \
            --host=/run/postgresql --username="$POSTGRES_USER" --dbname=postgres \
            --set=ON_ERROR_STOP=1 --set=db="$POSTGRES_DB" --set=owner="$POSTGRES_USER"
        "$bin/pg_ctl" --pgdata="$PGDATA" --wait --silent --mode=fast stop
    fi
    echo "sigmaq-postgres: created database $POSTGRES_DB for user $POSTGRES_USER" >&2
fi

exec "$bin/postgres" -D "$PGDATA" -c listen_addresses='*' \
    -c unix_socket_directories=/run/postgresql
