"""User emails are unique per organization, not across the platform: the unique constraint
on users.email becomes (organization_id, email), and email keeps an index of its own for
sign-in, which looks a user up by email alone.

Downgrading restores the global constraint; it refuses, naming the addresses, while an email
belongs to users of more than one organization (they cannot all keep it).

Revision ID: 0003
Revises: 0002
Create Date: 2026-12-20
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = "0003"
down_revision = "0002"
branch_labels = None
depends_on = None

# Names SQLite's unnamed constraints get when batch mode reflects them (0001 named none).
_NAMING = {"uq": "uq_%(table_name)s_%(column_0_name)s"}


def _email_constraint() -> str:
    """The name of the unique constraint on users.email alone, as this database calls it."""
    for uc in sa.inspect(op.get_bind()).get_unique_constraints("users"):
        if uc["column_names"] == ["email"]:
            return uc["name"] or "uq_users_email"
    raise RuntimeError("users has no unique constraint on email: not the schema of 0002")


def upgrade() -> None:
    name = _email_constraint()
    with op.batch_alter_table("users", naming_convention=_NAMING) as batch:
        batch.drop_constraint(name, type_="unique")
        batch.create_unique_constraint("uq_users_org_email", ["organization_id", "email"])
        batch.create_index("ix_users_email", ["email"])


def downgrade() -> None:
    shared = op.get_bind().execute(sa.text(
        "SELECT email FROM users GROUP BY email HAVING COUNT(*) > 1 ORDER BY email")).scalars()
    shared = list(shared)
    if shared:
        raise RuntimeError(
            f"cannot downgrade below 0003: {len(shared)} email(s) belong to users of several "
            f"organizations ({', '.join(shared[:10])}); give each its own address first")
    with op.batch_alter_table("users") as batch:
        batch.drop_index("ix_users_email")
        batch.drop_constraint("uq_users_org_email", type_="unique")
        batch.create_unique_constraint("users_email_key", ["email"])
