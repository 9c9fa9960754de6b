"""The alias history is append-only: the database refuses to update or delete its rows.

Revision ID: 0003
Revises: 0002
Create Date: 2026-12-14 00:05:00
"""
from alembic import op

revision = '0003'
down_revision = '0002'
branch_labels = None
depends_on = None

MESSAGE = "alias_events is append-only"


def upgrade() -> None:
    if op.get_bind().dialect.name == "postgresql":
        op.execute(f"""
            CREATE FUNCTION alias_events_append_only() RETURNS trigger LANGUAGE plpgsql AS $$
            BEGIN RAISE EXCEPTION '{MESSAGE}'; END $$""")
        op.execute("""
            CREATE TRIGGER alias_events_append_only BEFORE UPDATE OR DELETE ON alias_events
            FOR EACH ROW EXECUTE FUNCTION alias_events_append_only()""")
    else:
        for event in ("UPDATE", "DELETE"):
            op.execute(f"""
                CREATE TRIGGER alias_events_no_{event.lower()} BEFORE {event} ON alias_events
                BEGIN SELECT RAISE(ABORT, '{MESSAGE}'); END""")


def downgrade() -> None:
    if op.get_bind().dialect.name == "postgresql":
        op.execute("DROP TRIGGER alias_events_append_only ON alias_events")
        op.execute("DROP FUNCTION alias_events_append_only()")
    else:
        for event in ("update", "delete"):
            op.execute(f"DROP TRIGGER alias_events_no_{event}")
