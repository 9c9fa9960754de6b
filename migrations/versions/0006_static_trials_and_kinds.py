"""Sessions name their static (calibration) capture; training trials keep their movement kind.

Revision ID: 0006
Revises: 0005
Create Date: 2026-12-15 13:00:00
"""
from alembic import op
import sqlalchemy as sa

from autolabel.kinds import movement_kind

revision = '0006'
down_revision = '0005'
branch_labels = None
depends_on = None


def upgrade() -> None:
    # Columns added in place, not by a batch copy: SQLite cannot drop a table that other tables'
    # rows refer to, so a copy of `sessions` or `trials` fails on a database in use.
    sqlite = op.get_bind().dialect.name == "sqlite"
    static = sa.ForeignKey('captures.id', name=op.f('fk_sessions_static_capture_id_captures'))
    op.add_column('sessions', sa.Column('static_capture_id', sa.Integer(), static, nullable=True),
                  inline_references=sqlite)
    op.add_column('trials', sa.Column('kind', sa.String(length=40), nullable=False, server_default='unknown'))
    trials = sa.table('trials', sa.column('id', sa.Integer()), sa.column('file_name', sa.String()),
                      sa.column('kind', sa.String()))
    connection = op.get_bind()
    for trial_id, file_name in connection.execute(sa.select(trials.c.id, trials.c.file_name)).all():
        connection.execute(trials.update().where(trials.c.id == trial_id).values(kind=movement_kind(file_name)))


def downgrade() -> None:
    with op.batch_alter_table('trials', schema=None) as batch_op:
        batch_op.drop_column('kind')
    with op.batch_alter_table('sessions', schema=None) as batch_op:
        batch_op.drop_column('static_capture_id')
