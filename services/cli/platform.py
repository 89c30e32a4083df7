"""The platform's commands of the one CLI: `grip db upgrade`, `grip admin …`, `grip serve`,
`grip worker`, `grip demo`, `grip bench api`. `register(app)` adds them to `grip`."""

from __future__ import annotations

import contextlib
import os
import signal
import sys
from pathlib import Path

import typer

db_app = typer.Typer(help="The platform database.", no_args_is_help=True)
admin_app = typer.Typer(help="Accounts and API keys.", no_args_is_help=True)


def _fail(message: str, code: int = 1) -> typer.Exit:
    typer.echo(f"error: {message}", err=True)
    return typer.Exit(code)


@db_app.command("upgrade")
def db_upgrade(revision: str = typer.Option("head", help="Alembic revision")) -> None:
    """Create or migrate the database (GRIP_DATABASE_URL; default SQLite under var/)."""
    from services.store.migrate import upgrade

    typer.echo(f"database at revision {upgrade(revision=revision)}")


@admin_app.command("create-key")
def create_key(
    email: str = typer.Option(..., help="the user's email (created when new)"),
    org: str = typer.Option("default", help="organization (created when new)"),
    role: str = typer.Option("admin", help="role of a new user: admin or clinician"),
    name: str = typer.Option("cli", help="a label for the key"),
) -> None:
    """Create an API key; the key is printed as the last line (it is not stored)."""
    from services.store import accounts
    from services.store.db import transaction
    from services.store.migrate import upgrade

    upgrade()
    try:
        with transaction() as db:
            user = accounts.get_or_create_user(db, email, org, role)
            key, row = accounts.issue_key(db, user, name=name)
    except ValueError as e:
        raise _fail(str(e), 2) from e
    typer.echo(f"API key {row.prefix}… for {user.email} (organization {org}, {user.role})")
    typer.echo(key)


@admin_app.command("set-password")
def set_password(
    email: str = typer.Option(...),
    org: str = typer.Option(None, help="the user's organization (needed when the email has "
                                       "accounts in several)"),
    password: str = typer.Option(..., prompt=True, hide_input=True, confirmation_prompt=True,
                                 envvar="GRIP_NEW_PASSWORD"),
) -> None:
    """Set a user's password (for signing in at POST /api/v1/auth/token)."""
    from services.store import accounts
    from services.store.db import transaction

    with transaction() as db:
        try:
            user = accounts.user_by_email(db, email, org)
            if user is None:
                where = f" in organization {org}" if org else ""
                raise _fail(f"no user {email}{where}; create one with grip admin create-key", 2)
            accounts.set_password(db, user, password)
            org = user.organization.name
        except accounts.AmbiguousEmailError as e:
            raise _fail(f"{e}: give --org", 2) from e
        except ValueError as e:
            raise _fail(str(e), 2) from e
    typer.echo(f"password set for {email} (organization {org})")


def first_key() -> str | None:
    """A key for admin@localhost when the platform has no API key yet (fresh install)."""
    from services.store import accounts
    from services.store.db import transaction

    with transaction() as db:
        if accounts.active_key_count(db):
            return None
        user = accounts.get_or_create_user(db, "admin@localhost", accounts.DEFAULT_ORG)
        key, _ = accounts.issue_key(db, user, name="first key")
        return key


def lower_priority(nice: int) -> None:
    """This process `nice` steps lower in CPU priority, its autogroup too: the worker runs in
    a session of its own, and where the kernel groups sessions (sched_autogroup_enabled)
    CPU is shared between groups first, so the process's nice alone would not yield to the
    API (sched(7)). Children and threads inherit both."""
    if nice <= 0:
        return
    os.nice(nice)
    with contextlib.suppress(OSError):  # no autogroups (kernel or sandbox): nice suffices
        Path("/proc/self/autogroup").write_text(str(nice))


def _supervised_worker(concurrency: int, nice: int):  # noqa: ANN202 (a Supervisor)
    """The embedded worker, restarted (with backoff) whenever its parent process dies, `nice`
    steps below the API in CPU priority (its pool and beat inherit it): on a machine's few
    cores a run then takes what the API leaves, instead of starving its requests."""
    from workers.embedded_broker import die_with_parent
    from workers.supervise import Supervisor

    def preexec() -> None:
        die_with_parent()
        lower_priority(nice)

    cmd = [sys.executable, "-m", "services.cli.platform", "worker",
           "--concurrency", str(concurrency)]
    return Supervisor(cmd, env=os.environ.copy(), preexec=preexec).start()


def serve(
    host: str = typer.Option(None, help="interface (default GRIP_HOST, 127.0.0.1)"),
    port: int = typer.Option(None, help="port (default GRIP_PORT, 8000)"),
    with_worker: bool = typer.Option(False, "--with-worker",
                                     help="also run one worker (the embedded stack)"),
    concurrency: int = typer.Option(1, help="worker processes with --with-worker"),
) -> None:
    """Serve the API (migrating the database first); prints the URL and, on a fresh install,
    a first API key."""
    import uvicorn

    from services.settings import get_settings
    from services.store.migrate import upgrade
    from workers import embedded_broker

    s = get_settings()
    host, port = host or s.host, port or s.port
    upgrade()
    broker = embedded_broker.ensure(s.resolved_var_dir()) if s.embedded_broker else None
    worker = _supervised_worker(concurrency, s.embedded_worker_nice) if with_worker else None
    try:
        url = f"http://{host}:{port}"
        typer.echo(f"GRIP API on {url}  (docs: {url}/docs)")
        key = first_key()
        if key:
            typer.echo("first API key (shown once; send it as Authorization: Bearer <key>):")
            typer.echo(key)
        else:
            typer.echo("API keys exist already; make another with "
                       "`grip admin create-key --email you@clinic`")
        # uvicorn re-raises SIGTERM after its graceful shutdown: exit through `finally` then.
        signal.signal(signal.SIGTERM, lambda *_: sys.exit(0))
        from api.serving import TimedHttpToolsProtocol

        uvicorn.run("api.main:app", host=host, port=port, log_level="warning",
                    access_log=False, timeout_graceful_shutdown=5,
                    http=TimedHttpToolsProtocol)
    finally:
        if worker is not None:
            worker.stop()
        if broker is not None:
            broker.stop()


def worker(
    concurrency: int = typer.Option(1, help="processes (each runs one run at a time)"),
    beat: bool = typer.Option(True, help="also run the watchdog schedule (one per deployment)"),
    loglevel: str = typer.Option("info"),
    queues: str = typer.Option("runs,render,maintenance",
                               help="what it takes tasks from: runs (processing), render "
                                    "(preview videos), maintenance (the watchdog)"),
) -> None:
    """Run a Celery worker (torch at one thread per process, models loaded once each)."""
    from workers.launch import run_worker

    roles = tuple(q.strip() for q in queues.split(",") if q.strip())
    try:
        run_worker(concurrency=concurrency, beat=beat, loglevel=loglevel, roles=roles)
    except ValueError as e:
        raise _fail(str(e), 2) from e


def demo(
    api_url: str = typer.Option(None, help="API (default GRIP_API_URL, http://127.0.0.1:8000)"),
    key: str = typer.Option(None, envvar="GRIP_API_KEY",
                            help="API key (default: a temporary one in the local database)"),
    seconds: float = typer.Option(10.0, help="length of the example session"),
    out: Path = typer.Option(Path("var/demo"), help="where to save the result"),
    timeout: float = typer.Option(600.0, help="give up after this many seconds"),
) -> None:
    """Upload an example session, follow its run with a progress bar, and save the result;
    exits 0 only when the run succeeded."""
    from services.cli.demo import run_demo

    code = run_demo(api_url=api_url, key=key, seconds=seconds, out=out, timeout_s=timeout)
    raise typer.Exit(code)


def bench_api(
    api_url: str = typer.Option(None, help="benchmark this API (default: a private embedded "
                                           "stack started for the benchmark)"),
    key: str = typer.Option(None, envvar="GRIP_API_KEY"),
    session_seconds: float = typer.Option(60.0, help="length of the uploaded session"),
    rate: float = typer.Option(100.0, help="GET requests per second"),
    duration: float = typer.Option(60.0, help="seconds of GET load"),
    mode: str = typer.Option("idle worker", help="during the GET load: 'idle worker' (serve "
                             "--with-worker, nothing processing), 'plain' (grip serve alone) "
                             "or 'busy' (a run processing throughout)"),
) -> None:
    """Upload → succeeded latency with one worker, and GET latency p50/p95/p99 under load."""
    from services.cli.bench_api import bench_api as run

    run(api_url=api_url, key=key, session_seconds=session_seconds, rate=rate,
        duration=duration, mode=mode)


def bench_chaos(
    trials: int = typer.Option(20, help="kills, each at a random stage of a new run"),
    seconds: float = typer.Option(4.0, help="length of the uploaded sessions"),
    seed: int = typer.Option(0, help="random seed of the targets and stages"),
) -> None:
    """kill -9 worker pool processes, worker parents and the API at random stages of runs on
    a private embedded stack; prints runs lost, runs stuck and the time to recover (exit 1
    unless nothing was lost or stuck and every run recovered within 60 s)."""
    from services.cli.chaos import bench_chaos as run

    raise typer.Exit(run(trials=trials, seconds=seconds, seed=seed))


def bench_group(app: typer.Typer) -> typer.Typer:
    """The app's `bench` command group (created when the app has none yet)."""
    bench = next((g.typer_instance for g in app.registered_groups if g.name == "bench"), None)
    if bench is None:
        bench = typer.Typer(help="Benchmarks (they measure and print).", no_args_is_help=True)
        app.add_typer(bench, name="bench")
    return bench


def register(app: typer.Typer) -> None:
    """Add the platform commands to the `grip` Typer app."""
    app.add_typer(db_app, name="db")
    app.add_typer(admin_app, name="admin")
    app.command("serve")(serve)
    app.command("worker")(worker)
    app.command("demo")(demo)
    bench_group(app).command("api")(bench_api)
    bench_group(app).command("chaos")(bench_chaos)


def _standalone() -> typer.Typer:
    app = typer.Typer(no_args_is_help=True, add_completion=False)
    register(app)
    return app


if __name__ == "__main__":
    _standalone()()
