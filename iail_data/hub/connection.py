"""How we talk to a Hugging Face-compatible hub: endpoint, token, repo ids, and hub failures as one-line errors."""

from __future__ import annotations

import os
import re
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass

import httpx
from huggingface_hub import HfApi, constants, get_token
from huggingface_hub.errors import (
    EntryNotFoundError,
    HfHubHTTPError,
    HFValidationError,
    LocalEntryNotFoundError,
    OfflineModeIsEnabled,
    RepositoryNotFoundError,
    RevisionNotFoundError,
)
from huggingface_hub.utils import (
    are_progress_bars_disabled,
    disable_progress_bars,
    enable_progress_bars,
    validate_repo_id,
)

from iail_data.errors import IailError

# ORG/NAME: the hub's own rule for each part (letters, digits, '-', '_', '.'; no leading/trailing '-' or '.').
_REPO_ID = re.compile(r"^[A-Za-z0-9](?:[\w.-]*[A-Za-z0-9_])?/[A-Za-z0-9](?:[\w.-]*[A-Za-z0-9_])?$")


class HubError(IailError):
    """A push or pull that cannot go ahead or did not complete: bad repo id, no token, hub unreachable or refusing."""


@dataclass(frozen=True)
class HubTarget:
    """One repository on one hub, with the credentials to use for it. `repr` never shows the token."""

    repo_id: str
    endpoint: str
    token: str | None

    def __repr__(self) -> str:
        return f"HubTarget(repo_id={self.repo_id!r}, endpoint={self.endpoint!r}, token={'set' if self.token else None})"

    def api(self) -> HfApi:
        return HfApi(endpoint=self.endpoint, token=self.token)


def check_repo_id(repo_id: str) -> str:
    """The repo id unchanged when it is `org/name`, else one line saying what is wrong with it."""
    if not _REPO_ID.fullmatch(repo_id or ""):
        raise HubError(f"repo id {repo_id!r} is not ORG/NAME (letters, digits, '-', '_', '.'; one '/')")
    try:
        validate_repo_id(repo_id)
    except HFValidationError as exc:
        raise HubError(f"repo id {repo_id!r}: {str(exc).splitlines()[0]}") from None
    return repo_id


def resolve_endpoint(endpoint: str | None = None) -> str:
    """`--endpoint`, else `HF_ENDPOINT` (read now, not at import), else huggingface_hub's default."""
    value = endpoint or os.environ.get("HF_ENDPOINT") or constants.ENDPOINT
    if not re.match(r"^https?://[^/\s]+", value):
        raise HubError(f"hub endpoint {value!r} is not an http(s) URL")
    return value.rstrip("/")


def resolve_token(token: str | None = None, required: bool = True) -> str | None:
    """An explicit token, else `HF_TOKEN`, else the token `hf auth login` stored (huggingface_hub's own lookup)."""
    token = token or get_token()
    if token is None and required:
        raise HubError("no Hugging Face token: set HF_TOKEN or run `hf auth login` (a write token is needed to push)")
    return token


def hub_target(
    repo_id: str, endpoint: str | None = None, token: str | None = None, token_required: bool = True
) -> HubTarget:
    return HubTarget(check_repo_id(repo_id), resolve_endpoint(endpoint), resolve_token(token, token_required))


@contextmanager
def hub_session(target: HubTarget, action: str) -> Iterator[None]:
    """Network access for one explicit hub command, and every hub failure turned into one line naming the repo.

    The toolkit runs with HF_HUB_OFFLINE=1 so that nothing reaches a hub behind the user's back; `iail push` and
    `iail pull` are the user asking for exactly that, so they lift huggingface_hub's offline switch for their own
    requests and put it back afterwards.
    """
    was_offline = constants.HF_HUB_OFFLINE
    constants.HF_HUB_OFFLINE = False
    # huggingface_hub's own tqdm bars would interleave with our output (and the one-line errors); the CLI shows its own.
    bars_were_off = are_progress_bars_disabled()
    disable_progress_bars()
    try:
        yield
    except HubError:
        raise
    except Exception as exc:
        message = describe_hub_failure(exc, target, action)
        if message is None:
            raise
        raise HubError(message) from None
    finally:
        constants.HF_HUB_OFFLINE = was_offline
        if not bars_were_off:
            enable_progress_bars()


def describe_hub_failure(exc: BaseException, target: HubTarget, action: str) -> str | None:
    """One line for a failure huggingface_hub or httpx raised, or None when it is not a hub failure at all."""
    where = f"{target.repo_id} on {target.endpoint}"
    if isinstance(exc, (httpx.ConnectError, httpx.TimeoutException, httpx.NetworkError, OfflineModeIsEnabled)):
        text = f"cannot {action}: the hub at {target.endpoint} is unreachable ({type(exc).__name__}: {_first(exc)})"
    elif isinstance(exc, LocalEntryNotFoundError):  # what snapshot/hf_hub_download raise when the hub is unreachable
        cause = exc.__cause__ or exc.__context__
        detail = f"{type(cause).__name__}: {_first(cause)}" if cause else _first(exc)
        text = f"cannot {action}: the hub at {target.endpoint} is unreachable ({detail})"
    elif isinstance(exc, RevisionNotFoundError):
        text = f"cannot {action}: {where} has no such revision ({_server_message(exc)})"
    elif isinstance(exc, RepositoryNotFoundError):
        status = exc.response.status_code if exc.response is not None else None
        if status == 401:
            text = f"cannot {action}: the hub at {target.endpoint} refused the token (401 Unauthorized)"
        else:
            text = f"cannot {action}: no such repo {where} (or no access to it)"
    elif isinstance(exc, EntryNotFoundError):
        text = f"cannot {action}: {where}: {_first(exc)}"
    elif isinstance(exc, HfHubHTTPError):
        status = exc.response.status_code if exc.response is not None else "?"
        if status in (401, 403):
            text = f"cannot {action}: the hub at {target.endpoint} refused the token ({status}: {_server_message(exc)})"
        else:
            text = f"cannot {action}: the hub at {target.endpoint} answered {status} ({_server_message(exc)})"
    else:
        return None
    return scrub(text, target.token)


def scrub(text: str, token: str | None) -> str:
    """Belt and braces: whatever a server echoes back, the token never reaches the terminal or a log."""
    return text.replace(token, "***") if token else text


def _server_message(exc: HfHubHTTPError) -> str:
    return (exc.server_message or _first(exc)).splitlines()[0] if (exc.server_message or str(exc)) else "no message"


def _first(exc: BaseException) -> str:
    lines = [ln.strip() for ln in str(exc).splitlines() if ln.strip()]
    return lines[0] if lines else type(exc).__name__
