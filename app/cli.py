"""The ``errand`` command: serve, worker, world, users, db, simulate and experiment.

Every failure a user can cause (a bad setting, an unreachable database, a taken user
name) ends in one line on stderr and a non-zero exit code, never a traceback.
"""

from __future__ import annotations

import argparse
import asyncio
import getpass
import os
import socket
import sys
from collections.abc import Sequence
from typing import Any

from pydantic import ValidationError

from app.core.config import PlannerMode, Settings
from app.core.logging import configure_logging
from app.core.roles import Role

EXIT_USAGE = 2
EXIT_UNAVAILABLE = 3
EXIT_NOT_FOUND = 4


class CliError(Exception):
    """A failure to report as one line and an exit code."""

    def __init__(self, message: str, code: int = 1) -> None:
        super().__init__(message)
        self.code = code


def load_settings(**overrides: object) -> Settings:
    """Settings from the environment with CLI overrides; one clear line when invalid."""
    try:
        settings = Settings()
        if overrides:
            settings = Settings.model_validate(
                {**settings.model_dump(), **{k: v for k, v in overrides.items() if v is not None}}
            )
    except ValidationError as exc:
        problems = "; ".join(
            f"ERRAND_{'_'.join(str(p) for p in err['loc']).upper()}: {err['msg']}"
            for err in exc.errors()
        )
        raise CliError(f"errand: invalid configuration: {problems}", EXIT_USAGE) from None
    return settings


async def _require_database(settings: Settings) -> None:
    from app.db.engine import Database
    from app.db.health import check_database

    db = Database.connect(settings.database_url)
    try:
        health = await check_database(db)
    finally:
        await db.dispose()
    if not health.reachable:
        raise CliError(f"errand: {health.error}", EXIT_UNAVAILABLE)
    if health.revision != health.head:
        raise CliError(
            f"errand: the database schema is at {health.revision or 'nothing'}, this code "
            f"needs {health.head}: run `errand db upgrade` (or `make run`)",
            EXIT_UNAVAILABLE,
        )


def cmd_serve(args: argparse.Namespace) -> None:
    import uvicorn

    from app.main import create_app

    settings = load_settings(host=args.host, port=args.port)
    configure_logging(settings.log_level)
    if settings.admin_password is not None:
        from app.accounts.service import AccountError, validate_new_user

        try:
            validate_new_user("admin", settings.admin_password.get_secret_value())
        except AccountError as exc:
            raise CliError(
                f"errand: invalid configuration: ERRAND_ADMIN_PASSWORD: {exc.message}", EXIT_USAGE
            ) from None
    asyncio.run(_require_database(settings))
    host, port = settings.host, settings.port
    where: dict[str, Any] = {"host": host, "port": port}
    if args.fd is not None:
        # An inherited, already listening socket (socket activation): connections made
        # before the service is up wait in its backlog instead of being refused.
        with socket.socket(fileno=os.dup(args.fd)) as inherited:
            host, port = inherited.getsockname()[:2]
        where = {"fd": args.fd}
    print(
        f"Errand is starting on http://{host}:{port}/  "
        f"(dashboard at /, API docs at /docs; Ctrl-C stops it)",
        flush=True,
    )
    uvicorn.run(create_app(settings), **where, **uvicorn_options(settings))


def uvicorn_options(settings: Settings) -> dict[str, Any]:
    """How ``errand serve`` runs uvicorn: redacted logs, proxy headers only from
    ``ERRAND_FORWARDED_ALLOW_IPS`` (uvicorn's own default trusts 127.0.0.1), no
    ``Server`` header."""
    from uvicorn.config import LOGGING_CONFIG

    from app.core.logging import uvicorn_log_config

    trusted = settings.forwarded_allow_ips.strip()
    return {
        "log_level": settings.log_level.lower(),
        "log_config": uvicorn_log_config(LOGGING_CONFIG),
        "lifespan": "on",
        "proxy_headers": bool(trusted),
        "forwarded_allow_ips": trusted or None,
        "server_header": False,
    }


def cmd_db(args: argparse.Namespace) -> None:
    from app.db import migrate
    from app.db.engine import redact
    from app.db.health import describe_error

    settings = load_settings()
    try:
        if args.action == "upgrade":
            migrate.upgrade(settings.database_url, args.revision or "head")
        else:
            migrate.downgrade(settings.database_url, args.revision or "base")
    except (OSError, ConnectionError) as exc:
        raise CliError(
            f"errand: {describe_error(settings.database_url, exc)}", EXIT_UNAVAILABLE
        ) from None
    except Exception as exc:
        if type(exc).__module__.startswith(("sqlalchemy", "asyncpg", "sqlite3")):
            raise CliError(
                f"errand: {describe_error(settings.database_url, exc)}", EXIT_UNAVAILABLE
            ) from None
        raise
    print(f"database {redact(settings.database_url)}: {args.action} done")


async def _add_user(settings: Settings, args: argparse.Namespace, password: str) -> str:
    from app import bootstrap
    from app.accounts.service import AccountError

    container = bootstrap.build(settings)
    rooms = container.room_names
    if args.home_room is not None and args.home_room not in rooms:
        await container.close()
        raise CliError(
            f"errand: home_room: unknown room {args.home_room!r}; valid rooms: {', '.join(rooms)}"
        )
    try:
        user = await container.accounts.create_user(
            args.name, password, Role(args.role), args.home_room
        )
    except AccountError as exc:
        raise CliError(f"errand: {exc}", 1) from None
    finally:
        await container.close()
    return f"created {user.role.value} {user.username!r} (id {user.id})"


def _read_password(args: argparse.Namespace) -> str:
    """``--password``, else one line of stdin when it is not a terminal, else prompted twice."""
    password: str | None = args.password
    if password is None:
        if not sys.stdin.isatty():
            password = sys.stdin.readline().rstrip("\n")
        else:
            password = getpass.getpass(f"password for {args.name}: ")
            if getpass.getpass("again: ") != password:
                raise CliError("errand: the passwords differ", EXIT_USAGE)
    return password


def cmd_users_add(args: argparse.Namespace) -> None:
    settings = load_settings()
    asyncio.run(_require_database(settings))
    password = _read_password(args)
    print(asyncio.run(_add_user(settings, args, password)))


async def _list_users(settings: Settings) -> str:
    from app import bootstrap

    container = bootstrap.build(settings)
    try:
        users = await container.accounts.list_users()
    finally:
        await container.close()
    width = max([len(u.username) for u in users] + [4])
    lines = [f"{'name':<{width}}  role      state     home room  created"]
    for u in users:
        state = "active" if u.active else "disabled"
        created = u.created_at.strftime("%Y-%m-%d %H:%M")
        lines.append(
            f"{u.username:<{width}}  {u.role.value:<8}  {state:<8}  {u.home_room or '-':<9}  "
            f"{created}"
        )
    return "\n".join(lines)


async def _update_user(settings: Settings, name: str, **change: Any) -> str:
    from app import bootstrap
    from app.accounts.service import AccountError, UnknownUser

    container = bootstrap.build(settings)
    try:
        user, revoked = await container.accounts.update_user(name, **change)
    except UnknownUser as exc:
        raise CliError(f"errand: {exc}", EXIT_NOT_FOUND) from None
    except AccountError as exc:
        raise CliError(f"errand: {exc}", 1) from None
    finally:
        await container.close()
    state = "enabled" if user.active else "disabled"
    what = "password reset" if "password" in change else state
    ended = f"; {revoked} session{'s' if revoked != 1 else ''} signed out" if revoked else ""
    return f"{user.username}: {what}{ended}"


def cmd_users_list(args: argparse.Namespace) -> None:
    settings = load_settings()
    asyncio.run(_require_database(settings))
    print(asyncio.run(_list_users(settings)))


def cmd_users_passwd(args: argparse.Namespace) -> None:
    settings = load_settings()
    asyncio.run(_require_database(settings))
    password = _read_password(args)
    print(asyncio.run(_update_user(settings, args.name, password=password)))


def cmd_users_enable(args: argparse.Namespace) -> None:
    settings = load_settings()
    asyncio.run(_require_database(settings))
    print(asyncio.run(_update_user(settings, args.name, active=args.users_command == "enable")))


async def _run_worker(settings: Settings, robot_id: str | None) -> None:
    import signal

    from app import bootstrap
    from app.db.notify import listen
    from app.world.remote import WorldRefused

    container = bootstrap.build(settings)
    stop = asyncio.Event()
    loop = asyncio.get_running_loop()
    for sig in (signal.SIGINT, signal.SIGTERM):
        loop.add_signal_handler(sig, stop.set)
    try:
        async with bootstrap.running_worker(container, robot_id) as worker:
            # other processes' submissions, feedback and door changes wake it at once
            listener = asyncio.create_task(
                listen(settings.database_url, lambda _t: worker.wake.set(), stop)
            )
            where = f" in world {settings.world_url}" if settings.world_url else ""
            print(f"robot {worker.robot_id} working{where} (Ctrl-C stops it)", flush=True)
            try:
                await worker.run(stop)
            finally:
                stop.set()
                await listener
    except WorldRefused as exc:
        raise CliError(f"errand: {exc}", EXIT_USAGE) from None
    finally:
        await container.close()


async def _run_world(settings: Settings) -> None:
    import signal

    from app import bootstrap

    container = bootstrap.build(settings)
    stop = asyncio.Event()
    loop = asyncio.get_running_loop()
    for sig in (signal.SIGINT, signal.SIGTERM):
        loop.add_signal_handler(sig, stop.set)
    try:
        server = await bootstrap.build_world(container)
        task = asyncio.create_task(server.run(stop))
        ready = asyncio.ensure_future(server.ready.wait())
        await asyncio.wait({task, ready}, return_when="FIRST_COMPLETED")
        ready.cancel()
        if server.ready.is_set():
            host = server.url.split("://", 1)[1].rsplit(":", 1)[0]
            print(
                f"world {server.fleet.world.name} at ws://{host}:{server.port}/ "
                f"(robots {', '.join(server.fleet.robot_ids)}; Ctrl-C stops it)",
                flush=True,
            )
        await task
    except OSError as exc:
        raise CliError(f"errand: world: cannot listen ({exc})", EXIT_UNAVAILABLE) from None
    finally:
        await container.close()


def cmd_world(args: argparse.Namespace) -> None:
    settings = load_settings()
    configure_logging(settings.log_level)
    if settings.world_token is None:
        raise CliError(
            "errand world: set ERRAND_WORLD_TOKEN, the secret workers and API processes "
            "must send to connect (e.g. `openssl rand -hex 16`)",
            EXIT_USAGE,
        )
    asyncio.run(_require_database(settings))
    asyncio.run(_run_world(settings))


def cmd_worker(args: argparse.Namespace) -> None:
    settings = load_settings(robot_id=args.robot)
    configure_logging(settings.log_level)
    asyncio.run(_require_database(settings))
    asyncio.run(_run_worker(settings, args.robot))


def cmd_simulate(args: argparse.Namespace) -> None:
    from pathlib import Path

    from app import bootstrap
    from app.experiments import figures
    from app.experiments.runner import TaskFileError, format_table, load_scenario, run_scenario
    from app.robot.world import WorldError

    try:
        world = bootstrap.load_world_setting(load_settings().world)
    except (OSError, WorldError) as exc:
        raise CliError(f"errand: ERRAND_WORLD: {exc}", EXIT_USAGE) from None
    try:
        scenario = load_scenario(Path(args.tasks), world)
    except TaskFileError as exc:
        raise CliError(f"errand: {exc}", EXIT_USAGE) from None
    result = asyncio.run(
        run_scenario(
            scenario,
            seed=args.seed,
            mode=PlannerMode.OFF if args.no_adjustment else PlannerMode(args.mode),
            world=world,
            step_limit=args.max_steps,
            speed=args.speed,
        )
    )
    print(format_table(result))
    if args.out:
        out = Path(args.out)
        written = figures.write_run(result, out, title=Path(args.tasks).stem)
        print(f"wrote {', '.join(str(p) for p in written)}")
    if not result.completed:
        raise CliError(f"errand: stopped at the step limit ({args.max_steps})", 1)


def cmd_experiment(args: argparse.Namespace) -> None:
    import time
    from pathlib import Path

    from app.experiments.pool import default_workers
    from app.experiments.runner import TaskFileError
    from app.experiments.suite import run_experiment

    try:
        workers = args.workers or default_workers()
    except ValueError as exc:
        raise CliError(f"errand: {exc}", EXIT_USAGE) from None
    out = Path(args.out or f"var/experiments/{args.name}")
    tasks = Path(args.tasks) if args.tasks else None
    started = time.perf_counter()
    try:
        run_experiment(
            args.name,
            out,
            seed=args.seed,
            tasks=tasks,
            estimates=args.estimates,
            sets=args.sets,
            workers=workers,
        )
    except TaskFileError as exc:
        raise CliError(f"errand: {exc}", EXIT_USAGE) from None
    elapsed = time.perf_counter() - started
    reports = sorted(out.rglob("report.md"))
    for report in reports:
        print(report.read_text(encoding="utf-8"))
    print(f"wrote {out} ({len(reports)} report(s)) in {elapsed:.0f} s")


def _positive(text: str) -> int:
    """An argparse type: a whole number of at least 1."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a whole number") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, not {value}")
    return value


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="errand", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)

    serve = sub.add_parser("serve", help="run the API, the dashboard and one robot worker")
    serve.add_argument("--host", help="listen address (ERRAND_HOST)")
    serve.add_argument("--port", type=int, help="listen port (ERRAND_PORT)")
    serve.add_argument(
        "--fd",
        type=int,
        help="serve on this inherited, already listening socket instead of --host/--port",
    )
    serve.set_defaults(func=cmd_serve)

    worker = sub.add_parser("worker", help="run one robot worker as its own process")
    worker.add_argument("--robot", help="robot id (ERRAND_ROBOT_ID, default r1)")
    worker.set_defaults(func=cmd_worker)

    world = sub.add_parser(
        "world",
        help="run the simulated office of ERRAND_WORLD for remote workers (ERRAND_WORLD_URL)",
    )
    world.set_defaults(func=cmd_world)

    simulate = sub.add_parser(
        "simulate", help="run a task file headless through planner, queue, worker and simulator"
    )
    simulate.add_argument("--tasks", required=True, help="task file (JSON)")
    simulate.add_argument("--seed", type=int, default=1)
    simulate.add_argument(
        "--speed", type=float, default=0.0, help="0 = as fast as possible (default), 1 = real time"
    )
    simulate.add_argument("--out", help="folder for summary.json, trajectory.png, timeline.png")
    simulate.add_argument(
        "--mode",
        choices=[m.value for m in PlannerMode],
        default=PlannerMode.OPTIMISE.value,
        help="how the planner orders work (default optimise)",
    )
    simulate.add_argument(
        "--no-adjustment", action="store_true", help="the same as --mode off (no adjustment)"
    )
    simulate.add_argument("--max-steps", type=int, default=30_000)
    simulate.set_defaults(func=cmd_simulate)

    experiment = sub.add_parser(
        "experiment", help="reproduce the paper's experiments (results.json, report.md, PNGs)"
    )
    experiment.add_argument(
        "name", choices=["single", "seven", "changing", "random", "all", "generalise"]
    )
    experiment.add_argument("--seed", type=int, default=1)
    experiment.add_argument("--tasks", help="task file replacing the seven tasks (JSON)")
    experiment.add_argument("--out", help="output folder (default var/experiments/NAME)")
    experiment.add_argument(
        "--estimates",
        choices=["warm", "cold"],
        default="warm",
        help="seven, generalise: travel costs learned from 30 earlier random deliveries "
        "(warm, default) or the map prior only (cold)",
    )
    experiment.add_argument(
        "--sets", type=_positive, default=20, help="generalise: how many task sets (default 20)"
    )
    experiment.add_argument(
        "--workers",
        type=_positive,
        default=None,
        help="processes the independent runs share (default ERRAND_EXPERIMENT_WORKERS, "
        "else the CPU count; 1 runs them one after another; the results are the same)",
    )
    experiment.set_defaults(func=cmd_experiment)

    db = sub.add_parser("db", help="migrate the database (ERRAND_DATABASE_URL)")
    db.add_argument("action", choices=["upgrade", "downgrade"])
    db.add_argument("revision", nargs="?", help="default: head for upgrade, base for downgrade")
    db.set_defaults(func=cmd_db)

    users = sub.add_parser("users", help="manage accounts")
    users_sub = users.add_subparsers(dest="users_command", required=True)
    add = users_sub.add_parser("add", help="create a user")
    add.add_argument("name")
    add.add_argument("--role", choices=[r.value for r in Role], default=Role.MEMBER.value)
    add.add_argument("--password", help="prompted (or read from stdin) when absent")
    add.add_argument("--home-room", dest="home_room")
    add.set_defaults(func=cmd_users_add)
    users_sub.add_parser("list", help="every account, its role and state").set_defaults(
        func=cmd_users_list
    )
    passwd = users_sub.add_parser("passwd", help="set a new password (signs the user out)")
    passwd.add_argument("name")
    passwd.add_argument("--password", help="prompted (or read from stdin) when absent")
    passwd.set_defaults(func=cmd_users_passwd)
    for action, explain in (
        ("disable", "refuse sign-in and end every session of the user"),
        ("enable", "allow the user to sign in again"),
    ):
        toggle = users_sub.add_parser(action, help=explain)
        toggle.add_argument("name")
        toggle.set_defaults(func=cmd_users_enable)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``errand`` console script; returns the exit code."""
    args = build_parser().parse_args(argv)
    try:
        args.func(args)
    except CliError as exc:
        print(str(exc), file=sys.stderr)
        return exc.code
    except KeyboardInterrupt:
        return 130
    return 0


if __name__ == "__main__":
    sys.exit(main())
