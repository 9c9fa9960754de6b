"""Training audit: the suspected label swaps found in training trials, and their dismissal.

Revision ID: 0005
Revises: 0004
Create Date: 2026-12-15 12:45:00
"""
from alembic import op
import sqlalchemy as sa

revision = '0005'
down_revision = '0004'
branch_labels = None
depends_on = None


def upgrade() -> None:
    op.create_table('trial_findings',
    sa.Column('id', sa.Integer(), nullable=False),
    sa.Column('trial_id', sa.Integer(), nullable=False),
    sa.Column('label_a', sa.String(length=200), nullable=False),
    sa.Column('label_b', sa.String(length=200), nullable=False),
    sa.Column('start', sa.Integer(), nullable=False),
    sa.Column('stop', sa.Integer(), nullable=False),
    sa.Column('evidence', sa.Text(), nullable=False),
    sa.Column('job_id', sa.Integer(), nullable=True),
    sa.Column('dismissed_by', sa.String(length=200), nullable=True),
    sa.Column('dismissed_at', sa.DateTime(timezone=True), nullable=True),
    sa.Column('reason', sa.Text(), nullable=False),
    sa.Column('created_at', sa.DateTime(timezone=True), nullable=False),
    sa.ForeignKeyConstraint(['job_id'], ['jobs.id'], name=op.f('fk_trial_findings_job_id_jobs')),
    sa.ForeignKeyConstraint(['trial_id'], ['trials.id'], name=op.f('fk_trial_findings_trial_id_trials')),
    sa.PrimaryKeyConstraint('id', name=op.f('pk_trial_findings')),
    sa.UniqueConstraint('trial_id', 'label_a', 'label_b', 'start', 'stop',
                        name=op.f('uq_trial_findings_trial_id_label_a_label_b_start_stop'))
    )
    with op.batch_alter_table('trial_findings', schema=None) as batch_op:
        batch_op.create_index(batch_op.f('ix_trial_findings_trial_id'), ['trial_id'], unique=False)


def downgrade() -> None:
    with op.batch_alter_table('trial_findings', schema=None) as batch_op:
        batch_op.drop_index(batch_op.f('ix_trial_findings_trial_id'))
    op.drop_table('trial_findings')
