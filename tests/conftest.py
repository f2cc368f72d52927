import os

import pytest
import torch as th

# Two cores on CI: keep torch from oversubscribing when pytest-xdist runs workers
th.set_num_threads(int(os.environ.get("SB3_CT_TEST_THREADS", "1")))


@pytest.fixture
def tiny_kwargs():
    """CTDDPG kwargs that make a run of a few hundred steps take well under a second."""
    return dict(learning_starts=50, batch_size=32, policy_kwargs=dict(net_arch=[16, 16]), seed=0)


# ---- a throwaway PostgreSQL server for the distributed tests ---------------------------------------------------

POSTGRES_URL_VARIABLE = "SB3_CT_POSTGRES_URL"  # postgresql://user@host:port of a server to use instead of starting one
REQUIRE_POSTGRES_VARIABLE = "SB3_CT_REQUIRE_POSTGRES"  # set by .ci/run: a missing server fails instead of skipping


def _postgres_binary(name: str) -> str | None:
    import glob
    import shutil

    found = shutil.which(name)
    if found:
        return found
    candidates = sorted(glob.glob(f"/usr/lib/postgresql/*/bin/{name}"))
    return candidates[-1] if candidates else None


def _skip_or_fail(reason: str) -> None:
    if os.environ.get(REQUIRE_POSTGRES_VARIABLE):
        pytest.fail(f"{reason} ({REQUIRE_POSTGRES_VARIABLE} is set, so the PostgreSQL tests must run)")
    pytest.skip(reason)


@pytest.fixture(scope="session")
def postgres_url():
    """
    The URL of a PostgreSQL server (no database part): ``$SB3_CT_POSTGRES_URL``, or a cluster started for the
    session in a temporary folder (``initdb``, ``pg_ctl``; as the ``postgres`` user when running as root, since
    both refuse root) on a free local port, removed afterwards.
    """
    import shutil
    import socket
    import subprocess
    import tempfile
    from pathlib import Path

    given = os.environ.get(POSTGRES_URL_VARIABLE)
    if given:
        yield given.rstrip("/")
        return
    initdb, pg_ctl = _postgres_binary("initdb"), _postgres_binary("pg_ctl")
    if initdb is None or pg_ctl is None:
        _skip_or_fail(
            "PostgreSQL's initdb and pg_ctl are not installed: apt-get install -y postgresql, "
            f"or set {POSTGRES_URL_VARIABLE}"
        )
    as_user: list[str] = []
    base = Path(tempfile.mkdtemp(prefix="sb3ct-postgres-"))
    if os.geteuid() == 0:
        import pwd

        try:
            user = pwd.getpwnam("postgres")
        except KeyError:
            _skip_or_fail("running as root and there is no 'postgres' user to run initdb and pg_ctl as")
        shutil.chown(base, user.pw_uid, user.pw_gid)
        as_user = ["runuser", "-u", "postgres", "--"]
    os.chmod(base, 0o700)
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    data = base / "data"
    try:
        subprocess.run(
            [*as_user, initdb, "-D", str(data), "-A", "trust", "-U", "postgres", "-E", "UTF8", "--no-sync"],
            check=True,
            capture_output=True,
            text=True,
        )
        options = f"-p {port} -k {base} -c listen_addresses=127.0.0.1 -c fsync=off -c max_connections=200"
        subprocess.run(
            [*as_user, pg_ctl, "-D", str(data), "-l", str(base / "server.log"), "-w", "-o", options, "start"],
            check=True,
            capture_output=True,
            text=True,
        )
    except subprocess.CalledProcessError as error:
        shutil.rmtree(base, ignore_errors=True)
        _skip_or_fail(f"could not start a PostgreSQL server: {error.stderr or error.stdout}")
    try:
        yield f"postgresql://postgres@127.0.0.1:{port}"
    finally:
        subprocess.run([*as_user, pg_ctl, "-D", str(data), "-m", "immediate", "stop"], capture_output=True)
        shutil.rmtree(base, ignore_errors=True)


@pytest.fixture
def postgres_storage(postgres_url):
    """A fresh database on the PostgreSQL server, as the storage URL Optuna takes; dropped afterwards."""
    import uuid

    import psycopg

    name = f"sb3ct_{uuid.uuid4().hex[:12]}"
    connection = psycopg.connect(f"{postgres_url}/postgres", autocommit=True)
    with connection.cursor() as cursor:
        cursor.execute(f"CREATE DATABASE {name}")
    try:
        yield f"{postgres_url}/{name}"
    finally:
        with connection.cursor() as cursor:
            cursor.execute(f"DROP DATABASE IF EXISTS {name} WITH (FORCE)")
        connection.close()
