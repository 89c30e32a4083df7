"""Sign-in, API keys and users of the caller's organization."""

from __future__ import annotations

from datetime import timedelta
from typing import Annotated

from fastapi import APIRouter, Header, HTTPException, Request, Response, status
from sqlalchemy.exc import IntegrityError

from api import ratelimit
from api.deps import KEY_CACHE, KEY_COOKIE, Admin, Caller
from api.schemas import API, ErrorOut, KeyIn, KeyOut, NewKeyOut, RowId, TokenIn, UserIn, UserOut
from services.settings import get_settings
from services.store import accounts
from services.store.db import reading, transaction
from services.store.models import ApiKey, User, utcnow

router = APIRouter(tags=["auth"])


@router.post("/auth/token", response_model=NewKeyOut,
             responses={409: {"model": ErrorOut, "description": "the password is right for "
                              "this email in several organizations: name one"},
                        429: {"model": ErrorOut, "description": "too many wrong passwords"}})
def sign_in(body: TokenIn, request: Request) -> NewKeyOut:
    """Exchange email and password for a bearer token (expires after GRIP_TOKEN_TTL_H).
    Emails are unique per organization: without `organization` the password picks the
    account, and a password right for several of the email's accounts gets a 409 asking for
    the organization. After GRIP_SIGNIN_LIMIT wrong passwords from one address, or for one
    email, 429."""
    limit = get_settings().signin_limit
    who = (ratelimit.client_address(request),)
    email = (body.email.strip().lower()[:254],)
    ratelimit.check("signin-address", limit, *who)
    ratelimit.check("signin-email", limit, *email)
    with transaction() as db:
        try:
            got = accounts.sign_in(db, body.email, body.password,
                                   timedelta(hours=get_settings().token_ttl_h),
                                   body.organization)
        except accounts.AmbiguousEmailError as e:
            raise HTTPException(status.HTTP_409_CONFLICT,
                                f"{e.email} has accounts with this password in several "
                                f"organizations ({', '.join(e.organizations)}): sign in "
                                f"with `organization` set to one of them") from e
        if got is None:
            ratelimit.count_failure("signin-address", limit, *who)
            ratelimit.count_failure("signin-email", limit, *email)
            raise HTTPException(status.HTTP_401_UNAUTHORIZED, "wrong email or password")
        key, row = got
        return NewKeyOut(key=key, **KeyOut.model_validate(row, from_attributes=True)
                         .model_dump())


@router.post("/auth/cookie", status_code=204)
def set_key_cookie(who: Caller, request: Request,
                   authorization: Annotated[str, Header()]) -> Response:
    """Keep the bearer key of this request in an HttpOnly, SameSite=Strict cookie under
    /api/v1, for what a browser fetches without headers (video, downloads, event streams).
    The cookie is honoured for GET and HEAD only; it lasts as long as the key (a sign-in
    token) or the browser session (an API key)."""
    key = authorization.partition(" ")[2].strip()
    max_age = (max(0, int((who.expires_at - utcnow()).total_seconds()))
               if who.expires_at is not None else None)
    out = Response(status_code=204)
    out.set_cookie(KEY_COOKIE, key, max_age=max_age, path=API, httponly=True,
                   samesite="strict", secure=request.url.scheme == "https")
    return out


@router.delete("/auth/cookie", status_code=204)
def clear_key_cookie(request: Request) -> Response:
    """Remove the key cookie (signing out of the browser; the key itself stays valid)."""
    out = Response(status_code=204)
    out.delete_cookie(KEY_COOKIE, path=API, httponly=True, samesite="strict",
                      secure=request.url.scheme == "https")
    return out


@router.get("/me", response_model=UserOut)
def me(who: Caller) -> UserOut:
    with reading() as db:
        return UserOut.model_validate(db.get(User, who.user_id), from_attributes=True)


@router.get("/keys", response_model=list[KeyOut])
def list_keys(who: Caller) -> list[KeyOut]:
    """API keys of the organization (admins) or the caller's own (clinicians)."""
    with reading() as db:
        keys = accounts.api_keys(db, who.organization_id,
                                 None if who.is_admin else who.user_id)
        return [KeyOut.model_validate(k, from_attributes=True) for k in keys]


@router.post("/keys", response_model=NewKeyOut, status_code=201)
def create_key(who: Caller, body: KeyIn) -> NewKeyOut:
    """A new API key for the caller; the secret is in the answer only."""
    with transaction() as db:
        key, row = accounts.issue_key(db, db.get(User, who.user_id), name=body.name)
        return NewKeyOut(key=key, **KeyOut.model_validate(row, from_attributes=True)
                         .model_dump())


@router.delete("/keys/{key_id}", response_model=KeyOut)
def revoke_key(who: Caller, key_id: RowId) -> KeyOut:
    """Revoke a key: one's own, or any of the organization's for an admin."""
    with transaction() as db:
        row = db.get(ApiKey, key_id)
        if row is None or row.organization_id != who.organization_id or (
                not who.is_admin and row.user_id != who.user_id):
            raise HTTPException(status.HTTP_404_NOT_FOUND, f"no key {key_id}")
        accounts.revoke_key(db, who.organization_id, key_id)
        out = KeyOut.model_validate(row, from_attributes=True)
    KEY_CACHE.forget(key_id=key_id)
    return out


@router.get("/users", response_model=list[UserOut])
def list_users(who: Admin) -> list[UserOut]:
    with reading() as db:
        return [UserOut.model_validate(u, from_attributes=True)
                for u in accounts.users(db, who.organization_id)]


@router.post("/users", response_model=UserOut, status_code=201,
             responses={409: {"model": ErrorOut, "description": "the organization has an "
                              "account with this email"}})
def create_user(who: Admin, body: UserIn) -> UserOut:
    """Add a user to the organization (with a password to sign in with, optionally). Emails
    are unique per organization: one that another organization uses is not this one's
    business and does not stop it."""
    taken = HTTPException(status.HTTP_409_CONFLICT,
                          f"{body.email} already has an account in this organization")
    with transaction() as db:
        if accounts.email_taken(db, who.organization_id, body.email):
            raise taken
        org = db.get(accounts.Organization, who.organization_id)
        try:
            user = accounts.get_or_create_user(db, body.email, org.name, body.role)
            if body.password:
                accounts.set_password(db, user, body.password)
        except IntegrityError as e:  # made by a concurrent request since the check
            raise taken from e
        except ValueError as e:
            raise HTTPException(status.HTTP_422_UNPROCESSABLE_CONTENT, str(e)) from e
        return UserOut.model_validate(user, from_attributes=True)
