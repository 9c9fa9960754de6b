"""Alembic environment: migrates the database named by the caller or by the settings."""
from alembic import context

from service.db import JSONType, UTCDateTime, create_db_engine, load_models
from service.settings import Settings


def render_item(type_, obj, autogen_context):
    """Render our column types as plain SQLAlchemy ones, so migrations stand alone."""
    if type_ != "type":
        return False
    if isinstance(obj, UTCDateTime):
        return "sa.DateTime(timezone=True)"
    if isinstance(obj, JSONType):
        autogen_context.imports.add("from sqlalchemy.dialects import postgresql")
        return 'sa.JSON().with_variant(postgresql.JSONB(), "postgresql")'
    return False


config = context.config
url = config.attributes.get("database_url") or Settings().database_url
engine = create_db_engine(url)
try:
    with engine.connect() as connection:
        context.configure(
            connection=connection,
            target_metadata=load_models(),
            render_as_batch=True,
            transactional_ddl=True,  # SQLite too: service.db makes SQLAlchemy emit its BEGIN
            render_item=render_item,
            compare_type=True,
        )
        with context.begin_transaction():
            context.run_migrations()
finally:
    engine.dispose()
