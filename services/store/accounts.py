"""Organizations, users and their bearer credentials."""

from __future__ import annotations

from dataclasses import dataclass
from datetime import datetime, timedelta

from sqlalchemy import select
from sqlalchemy.orm import Session

from services.store.credentials import hash_key, hash_password, new_key, verify_password
from services.store.models import ApiKey, KeyKind, Organization, Role, User, utcnow

DEFAULT_ORG = "default"


@dataclass(frozen=True)
class Principal:
    """Who a request acts as."""

    user_id: int
    organization_id: int
    role: str
    key_id: int
    expires_at: datetime | None = None

    @property
    def is_admin(self) -> bool:
        return self.role == Role.admin.value


def get_or_create_org(db: Session, name: str) -> Organization:
    name = name.strip()
    if not name:
        raise ValueError("organization name must not be empty")
    org = db.scalar(select(Organization).where(Organization.name == name))
    if org is None:
        org = Organization(name=name)
        db.add(org)
        db.flush()
    return org


class AmbiguousEmailError(ValueError):
    """An email that belongs to users of several organizations, where none was named."""

    def __init__(self, email: str, organizations: list[str]) -> None:
        self.email, self.organizations = email, organizations
        super().__init__(f"{email} has accounts in {len(organizations)} organizations "
                         f"({', '.join(organizations)}): name the organization")


def normalise_email(email: str) -> str:
    """The stored form of an email (trimmed, lower-cased); ValueError when it is none."""
    email = email.strip().lower()
    if "@" not in email or len(email) > 254:
        raise ValueError(f"{email!r} is not an email address")
    return email


def get_or_create_user(db: Session, email: str, org_name: str = DEFAULT_ORG,
                       role: str = Role.admin.value) -> User:
    """The user with `email` in organization `org_name` (created there with `role` when new).
    Emails are unique per organization: the same address may have an account in another."""
    email = normalise_email(email)
    if role not in {r.value for r in Role}:
        raise ValueError(f"role {role!r}: use one of {', '.join(r.value for r in Role)}")
    org = get_or_create_org(db, org_name)
    user = db.scalar(select(User).where(User.organization_id == org.id, User.email == email))
    if user is None:
        user = User(organization_id=org.id, email=email, role=role)
        db.add(user)
        db.flush()
    return user


def users_by_email(db: Session, email: str, org_name: str | None = None) -> list[User]:
    """The users with `email` (in organization `org_name` only, when given), by id."""
    q = select(User).where(User.email == email.strip().lower()).order_by(User.id)
    if org_name is not None:
        q = q.join(Organization, Organization.id == User.organization_id).where(
            Organization.name == org_name.strip())
    return list(db.scalars(q))


def user_by_email(db: Session, email: str, org_name: str | None = None) -> User | None:
    """The one user with `email` (in `org_name` when given); None when there is none, and
    AmbiguousEmailError when several organizations have it and none was named."""
    found = users_by_email(db, email, org_name)
    if len(found) > 1:
        raise AmbiguousEmailError(found[0].email, sorted(u.organization.name for u in found))
    return found[0] if found else None


def set_password(db: Session, user: User, password: str) -> None:
    user.password_hash = hash_password(password)


def issue_key(db: Session, user: User, name: str = "", kind: KeyKind = KeyKind.api_key,
              ttl: timedelta | None = None) -> tuple[str, ApiKey]:
    """A new bearer credential for `user`: (the key, shown once; its row)."""
    key, prefix, digest = new_key()
    row = ApiKey(organization_id=user.organization_id, user_id=user.id, name=name,
                 kind=kind.value, prefix=prefix, key_hash=digest,
                 expires_at=utcnow() + ttl if ttl else None)
    db.add(row)
    db.flush()
    return key, row


def authenticate(db: Session, key: str, now: datetime | None = None) -> Principal | None:
    """The principal a bearer key stands for, or None (unknown, revoked or expired)."""
    now = now or utcnow()
    row = db.execute(
        select(ApiKey.id, ApiKey.user_id, ApiKey.organization_id, ApiKey.revoked_at,
               ApiKey.expires_at, User.role)
        .join(User, User.id == ApiKey.user_id)
        .where(ApiKey.key_hash == hash_key(key))
    ).first()
    if row is None or row.revoked_at is not None or (row.expires_at and row.expires_at <= now):
        return None
    return Principal(user_id=row.user_id, organization_id=row.organization_id, role=row.role,
                     key_id=row.id, expires_at=row.expires_at)


def sign_in(db: Session, email: str, password: str, ttl: timedelta,
            org_name: str | None = None) -> tuple[str, ApiKey] | None:
    """A token for a correct email and password, else None. Without `org_name` the password
    picks the account among the organizations that have the email; AmbiguousEmailError when it is
    right for several (only someone who knows the password learns that)."""
    candidates = users_by_email(db, email, org_name)
    if not candidates:
        verify_password(None, password)  # the cost of a real check: no hint that none exists
        return None
    matched = [u for u in candidates if verify_password(u.password_hash, password)]
    if len(matched) > 1:
        raise AmbiguousEmailError(matched[0].email, sorted(u.organization.name for u in matched))
    if not matched:
        return None
    return issue_key(db, matched[0], name="sign-in", kind=KeyKind.token, ttl=ttl)


def revoke_key(db: Session, organization_id: int, key_id: int) -> ApiKey | None:
    row = db.get(ApiKey, key_id)
    if row is None or row.organization_id != organization_id:
        return None
    if row.revoked_at is None:
        row.revoked_at = utcnow()
    return row


def active_key_count(db: Session) -> int:
    from sqlalchemy import func

    return int(db.scalar(select(func.count()).select_from(ApiKey).where(
        ApiKey.revoked_at.is_(None), ApiKey.kind == KeyKind.api_key.value)) or 0)


def api_keys(db: Session, organization_id: int, user_id: int | None = None) -> list[ApiKey]:
    """The organization's API keys (only `user_id`'s when given), by id."""
    q = select(ApiKey).where(ApiKey.organization_id == organization_id,
                             ApiKey.kind == KeyKind.api_key.value).order_by(ApiKey.id)
    if user_id is not None:
        q = q.where(ApiKey.user_id == user_id)
    return list(db.scalars(q))


def users(db: Session, organization_id: int) -> list[User]:
    """The organization's users, by id."""
    return list(db.scalars(select(User).where(User.organization_id == organization_id)
                           .order_by(User.id)))


def email_taken(db: Session, organization_id: int, email: str) -> bool:
    """Whether the organization has an account with this email (trimmed, lower-cased)."""
    return db.scalar(select(User.id).where(User.organization_id == organization_id,
                                           User.email == email.strip().lower())) is not None
