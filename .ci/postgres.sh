# Sourced by .ci/run: a throw-away PostgreSQL server for the tests of Optuna studies shared by several workers.
# start_postgres: Debian's server (installed with apt-get when missing), its own data folder under /tmp, reachable
# only through a unix socket in that folder; exports SB3_FDMARL_TEST_POSTGRES_URL. stop_postgres: stops and deletes it.

start_postgres() {
    local bin_dir
    bin_dir=$(ls -d /usr/lib/postgresql/*/bin 2>/dev/null | sort -V | tail -n 1)
    if [ -z "$bin_dir" ]; then
        echo "installing Debian's postgresql package"
        apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq postgresql >/dev/null
        bin_dir=$(ls -d /usr/lib/postgresql/*/bin | sort -V | tail -n 1)
    fi
    local run_as=()
    if [ "$(id -u)" = 0 ]; then  # the server refuses to run as root
        id postgres >/dev/null 2>&1 || useradd --system --no-create-home postgres
        run_as=(runuser -u postgres --)
    fi
    pushd / >/dev/null  # the postgres user may not enter the caller's folder
    PG_ROOT=$(mktemp -d /tmp/sb3_fdmarl_pg.XXXXXX)
    [ "$(id -u)" = 0 ] && chown postgres "$PG_ROOT"
    "${run_as[@]}" "$bin_dir/initdb" -D "$PG_ROOT/data" -A trust -U postgres --no-sync >/dev/null
    "${run_as[@]}" "$bin_dir/pg_ctl" -D "$PG_ROOT/data" -l "$PG_ROOT/server.log" -w \
        -o "-k $PG_ROOT -c listen_addresses= -p 5439 -c fsync=off" start >/dev/null
    "${run_as[@]}" "$bin_dir/createdb" -h "$PG_ROOT" -p 5439 -U postgres optuna_ci
    PG_BIN_DIR=$bin_dir
    PG_RUN_AS=("${run_as[@]}")
    popd >/dev/null
    export SB3_FDMARL_TEST_POSTGRES_URL="postgresql+psycopg2://postgres@/optuna_ci?host=$PG_ROOT&port=5439"
    echo "PostgreSQL $("$bin_dir/postgres" --version | awk '{print $3}') running for the tests: $SB3_FDMARL_TEST_POSTGRES_URL"
}

stop_postgres() {
    if [ -n "${PG_ROOT:-}" ] && [ -d "$PG_ROOT/data" ]; then
        (cd / && "${PG_RUN_AS[@]}" "$PG_BIN_DIR/pg_ctl" -D "$PG_ROOT/data" -m immediate stop >/dev/null) || true
        rm -rf "$PG_ROOT"
    fi
}
