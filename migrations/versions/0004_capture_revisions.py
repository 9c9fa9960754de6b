"""Capture revisions: results become numbered, immutable revisions (corrections among them),
reviews of captures, and training trials that keep the capture and revision they came from.

Revision ID: 0004
Revises: 0003
Create Date: 2026-12-15 12:15:00
"""
from alembic import op
import sqlalchemy as sa
from sqlalchemy.dialects import postgresql

JSON = sa.JSON().with_variant(postgresql.JSONB(), "postgresql")

revision = '0004'
down_revision = '0003'
branch_labels = None
depends_on = None

MESSAGE = "results (revisions) are immutable"


def upgrade() -> None:
    with op.batch_alter_table('results', schema=None) as batch_op:
        batch_op.add_column(sa.Column('number', sa.Integer(), nullable=True))
        batch_op.add_column(sa.Column('parent', sa.Integer(), nullable=True))
        batch_op.add_column(sa.Column('author', sa.String(length=200), nullable=False,
                                      server_default='labeller'))
        batch_op.add_column(sa.Column('reason', sa.Text(), nullable=False, server_default=''))
        batch_op.add_column(sa.Column('edits', JSON, nullable=False, server_default=sa.text("'[]'")))
        batch_op.alter_column('job_id', existing_type=sa.Integer(), nullable=True)
    # the results stored so far are the labeller's revisions 1, 2, ... of their captures
    op.execute("UPDATE results SET number = (SELECT count(*) FROM results AS earlier "
               "WHERE earlier.capture_id = results.capture_id AND earlier.id <= results.id)")
    with op.batch_alter_table('results', schema=None) as batch_op:
        batch_op.alter_column('number', existing_type=sa.Integer(), nullable=False)
        for column, kind in (('author', sa.String(length=200)), ('reason', sa.Text()), ('edits', JSON)):
            batch_op.alter_column(column, existing_type=kind, server_default=None)
        batch_op.create_unique_constraint(batch_op.f('uq_results_capture_id_number'), ['capture_id', 'number'])

    op.create_table('reviews',
    sa.Column('id', sa.Integer(), nullable=False),
    sa.Column('capture_id', sa.Integer(), nullable=False),
    sa.Column('result_id', sa.Integer(), nullable=False),
    sa.Column('state', sa.String(length=16), nullable=False),
    sa.Column('author', sa.String(length=200), nullable=False),
    sa.Column('created_at', sa.DateTime(timezone=True), nullable=False),
    sa.CheckConstraint("state IN ('accepted', 'needs-work')", name=op.f('ck_reviews_state')),
    sa.ForeignKeyConstraint(['capture_id'], ['captures.id'], name=op.f('fk_reviews_capture_id_captures')),
    sa.ForeignKeyConstraint(['result_id'], ['results.id'], name=op.f('fk_reviews_result_id_results')),
    sa.PrimaryKeyConstraint('id', name=op.f('pk_reviews'))
    )
    with op.batch_alter_table('reviews', schema=None) as batch_op:
        batch_op.create_index(batch_op.f('ix_reviews_capture_id'), ['capture_id'], unique=False)

    with op.batch_alter_table('trials', schema=None) as batch_op:
        batch_op.add_column(sa.Column('capture_id', sa.Integer(), nullable=True))
        batch_op.add_column(sa.Column('revision', sa.Integer(), nullable=True))
        batch_op.create_index(batch_op.f('ix_trials_capture_id'), ['capture_id'], unique=False)
        batch_op.create_foreign_key(batch_op.f('fk_trials_capture_id_captures'), 'captures',
                                    ['capture_id'], ['id'])

    if op.get_bind().dialect.name == "postgresql":
        op.execute(f"""
            CREATE FUNCTION results_immutable() RETURNS trigger LANGUAGE plpgsql AS $$
            BEGIN RAISE EXCEPTION '{MESSAGE}'; END $$""")
        op.execute("""
            CREATE TRIGGER results_immutable BEFORE UPDATE OR DELETE ON results
            FOR EACH ROW EXECUTE FUNCTION results_immutable()""")
    else:
        for event in ("UPDATE", "DELETE"):
            op.execute(f"""
                CREATE TRIGGER results_no_{event.lower()} BEFORE {event} ON results
                BEGIN SELECT RAISE(ABORT, '{MESSAGE}'); END""")


def downgrade() -> None:
    if op.get_bind().dialect.name == "postgresql":
        op.execute("DROP TRIGGER results_immutable ON results")
        op.execute("DROP FUNCTION results_immutable()")
    else:
        for event in ("update", "delete"):
            op.execute(f"DROP TRIGGER results_no_{event}")

    with op.batch_alter_table('trials', schema=None) as batch_op:
        batch_op.drop_constraint(batch_op.f('fk_trials_capture_id_captures'), type_='foreignkey')
        batch_op.drop_index(batch_op.f('ix_trials_capture_id'))
        batch_op.drop_column('revision')
        batch_op.drop_column('capture_id')

    with op.batch_alter_table('reviews', schema=None) as batch_op:
        batch_op.drop_index(batch_op.f('ix_reviews_capture_id'))
    op.drop_table('reviews')

    # corrections have no label job: only the labeller's revisions go back to the old table
    op.execute("DELETE FROM results WHERE job_id IS NULL")
    with op.batch_alter_table('results', schema=None) as batch_op:
        batch_op.drop_constraint(batch_op.f('uq_results_capture_id_number'), type_='unique')
        batch_op.alter_column('job_id', existing_type=sa.Integer(), nullable=False)
        batch_op.drop_column('edits')
        batch_op.drop_column('reason')
        batch_op.drop_column('author')
        batch_op.drop_column('parent')
        batch_op.drop_column('number')
