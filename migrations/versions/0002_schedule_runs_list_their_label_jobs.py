"""Schedule runs list their label jobs; their summary is counted from those jobs.

Revision ID: 0002
Revises: 0001
Create Date: 2026-12-13 23:47:16.182807
"""
from alembic import op
import sqlalchemy as sa
from sqlalchemy.dialects import postgresql

revision = '0002'
down_revision = '0001'
branch_labels = None
depends_on = None


def upgrade() -> None:
    with op.batch_alter_table('schedule_runs', schema=None) as batch_op:
        batch_op.add_column(sa.Column('label_job_ids', sa.JSON().with_variant(postgresql.JSONB(), "postgresql"),
                                      nullable=False, server_default=sa.text("'[]'")))
        batch_op.drop_column('labelled')
        batch_op.drop_column('finished_at')
        batch_op.drop_column('failed')


def downgrade() -> None:
    with op.batch_alter_table('schedule_runs', schema=None) as batch_op:
        batch_op.add_column(sa.Column('failed', sa.Integer(), nullable=False, server_default="0"))
        batch_op.add_column(sa.Column('finished_at', sa.DateTime(timezone=True), nullable=True))
        batch_op.add_column(sa.Column('labelled', sa.Integer(), nullable=False, server_default="0"))
        batch_op.drop_column('label_job_ids')
