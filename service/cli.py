"""The service's commands: `serve`, `db` and `keys`, registered by the console script.

They import SQLAlchemy, FastAPI and uvicorn only when they run.
"""
from __future__ import annotations

import argparse
import functools
import sys
from collections.abc import Callable


def add_commands(commands: argparse._SubParsersAction) -> None:
    """Register `serve`, `db` and `keys` on the `autolabel` parser."""
    serve = commands.add_parser("serve", help="serve the REST API")
    serve.add_argument("--host", default=None, help="default: AUTOLABEL_HOST (127.0.0.1)")
    serve.add_argument("--port", type=int, default=None, help="default: AUTOLABEL_PORT (8000)")
    serve.set_defaults(handler=_serve)

    db = commands.add_parser("db", help="manage the database schema (AUTOLABEL_DATABASE_URL)")
    db_commands = db.add_subparsers(dest="db_command", required=True)
    upgrade = db_commands.add_parser("upgrade", help="migrate the database to the newest schema")
    upgrade.add_argument("revision", nargs="?", default="head")
    upgrade.set_defaults(handler=_db_upgrade)
    downgrade = db_commands.add_parser("downgrade", help="migrate back (`base`: drop all)")
    downgrade.add_argument("revision")
    downgrade.set_defaults(handler=_db_downgrade)
    current = db_commands.add_parser("current", help="show the database's migration revision")
    current.set_defaults(handler=_db_current)

    keys = commands.add_parser("keys", help="manage API keys")
    key_commands = keys.add_subparsers(dest="keys_command", required=True)
    create = key_commands.add_parser("create", help="create a key and print it (once)")
    create.add_argument("--role", required=True, choices=("admin", "operator", "reader"))
    create.add_argument("--name", default="", help="who or what uses the key")
    create.set_defaults(handler=_keys_create)
    listing = key_commands.add_parser("list", help="list keys (never their secrets)")
    listing.set_defaults(handler=_keys_list)
    revoke = key_commands.add_parser("revoke", help="revoke a key by its id")
    revoke.add_argument("id", type=int)
    revoke.set_defaults(handler=_keys_revoke)


def one_line_errors(command: Callable[[argparse.Namespace], int | None]):
    """Turn any failure of a service command into one line on stderr and exit code 1."""

    @functools.wraps(command)
    def run(args: argparse.Namespace) -> int:
        try:
            return command(args) or 0
        except Exception as error:  # noqa: BLE001 - the command line shows no tracebacks
            cause = getattr(error, "orig", None) or error
            message = (str(cause).strip().splitlines() or [type(cause).__name__])[0]
            print(f"autolabel: error: {message}", file=sys.stderr)
            return 1

    return run


def _settings():
    from service.settings import Settings

    return Settings()


@one_line_errors
def _db_upgrade(args: argparse.Namespace) -> None:
    from service.db import current_revision, upgrade

    url = _settings().database_url
    upgrade(url, args.revision)
    print(f"database at migration {current_revision(url)}")


@one_line_errors
def _db_downgrade(args: argparse.Namespace) -> None:
    from service.db import current_revision, downgrade

    url = _settings().database_url
    downgrade(url, args.revision)
    print(f"database at migration {current_revision(url) or 'none'}")


@one_line_errors
def _db_current(args: argparse.Namespace) -> None:
    from service.db import current_revision, head_revision

    current = current_revision(_settings().database_url)
    print(f"current: {current or 'none'}  newest: {head_revision()}")


@one_line_errors
def _serve(args: argparse.Namespace) -> None:
    import uvicorn

    from service.app import create_app
    from service.db import require_current
    from service.logs import configure_logging

    settings = _settings()
    require_current(settings.database_url)
    configure_logging(settings.log_level)
    uvicorn.run(create_app(settings), host=args.host or settings.host, port=args.port or settings.port,
                log_config=None)


def _database():
    from service.db import Database, require_current

    settings = _settings()
    require_current(settings.database_url)
    return Database.of(settings)


@one_line_errors
def _keys_create(args: argparse.Namespace) -> None:
    from service.auth.service import create_key

    db = _database()
    with db.transaction() as session:
        key, secret = create_key(session, args.name or f"{args.role} key", args.role)
    print(secret)
    print(f"key {key.id} ({key.role}, {key.name!r}): keep it safe, it is not shown again",
          file=sys.stderr)


@one_line_errors
def _keys_list(args: argparse.Namespace) -> None:
    from sqlalchemy import select

    from service.auth.models import ApiKey

    with _database().transaction() as session:
        for key in session.scalars(select(ApiKey).order_by(ApiKey.id)):
            revoked = f"revoked {key.revoked_at:%Y-%m-%d %H:%M}" if key.revoked_at else "live"
            print(f"{key.id:>4}  {key.prefix}…  {key.role:<8}  {revoked:<24}  {key.name}")


@one_line_errors
def _keys_revoke(args: argparse.Namespace) -> None:
    from service.auth.models import ApiKey
    from service.auth.service import revoke

    with _database().transaction() as session:
        key = session.get(ApiKey, args.id)
        if key is None:
            raise LookupError(f"no API key {args.id}")
        revoke(key)
    print(f"key {args.id} revoked")
