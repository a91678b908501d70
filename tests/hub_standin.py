"""A Hugging Face Hub stand-in on 127.0.0.1: the endpoints huggingface_hub 1.x calls to push and pull a repo.

The public hub is out of reach from this machine, so the hub tests run against this server instead. It speaks the
same HTTP as huggingface.co for what `iail push` / `iail pull` use, as read from huggingface_hub's `hf_api.py`,
`_commit_api.py`, `file_download.py` and `_snapshot_download.py`:

- `POST /api/repos/create`, `GET /api/{type}s/{id}[/revision/{rev}]` (repo info with `sha` and `siblings`);
- `POST /api/validate-yaml` (called before a README.md is committed);
- `POST /api/{type}s/{id}/preupload/{rev}`: every file is answered `uploadMode: "regular"` with the blob id it has at
  that revision, so the client sends contents inline and never takes the LFS / Xet paths;
- `POST /api/{type}s/{id}/commit/{rev}`: the ndjson commit (header, base64 `file`, `deletedFile`, `deletedFolder`);
- `POST|DELETE /api/{type}s/{id}/tag/...`, `POST /api/{type}s/{id}/branch/{name}`, `GET /api/{type}s/{id}/refs`;
- `GET /api/{type}s/{id}/tree/{rev}[/{path}]`, `POST /api/{type}s/{id}/paths-info/{rev}`;
- `HEAD|GET /[{type}s/]{id}/resolve/{rev}/{path}` with `X-Repo-Commit`, `ETag` and `Content-Length`.

Revisions are git-like: each commit gets a 40-hex id over its parent, tree and message, branches and tags point at
commits, and blobs are stored by their git blob id in a directory on disk. Writes need `Authorization: Bearer
<token>` with one of the server's tokens; errors carry the `X-Error-Code` headers huggingface_hub maps to its
exception types. `fail_next(route)` makes the next request to a route answer 500, to test interrupted pushes.
"""

from __future__ import annotations

import base64
import hashlib
import json
import re
import socket
import threading
from dataclasses import dataclass, field
from datetime import UTC, datetime
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from typing import Any
from urllib.parse import parse_qs, unquote, urlsplit

GITATTRIBUTES = b"*.parquet filter=lfs diff=lfs merge=lfs -text\n"
_REPO_TYPES = {"datasets": "dataset", "models": "model", "spaces": "space"}


def git_blob_id(content: bytes) -> str:
    """The id git (and the hub, for regular files) gives a blob: sha1 over a `blob <size>\\0` header and the bytes."""
    return hashlib.sha1(b"blob %d\0" % len(content) + content).hexdigest()


@dataclass
class Commit:
    oid: str
    parent: str | None
    tree: dict[str, str]  # path -> blob id
    title: str
    date: str


@dataclass
class Repo:
    repo_type: str
    repo_id: str
    private: bool
    created_at: str
    commits: dict[str, Commit] = field(default_factory=dict)
    branches: dict[str, str] = field(default_factory=dict)
    tags: dict[str, str] = field(default_factory=dict)

    def resolve(self, revision: str) -> Commit | None:
        oid = self.branches.get(revision) or self.tags.get(revision)
        if oid is None and revision in self.commits:
            oid = revision
        return self.commits.get(oid) if oid else None


class HubError(Exception):
    def __init__(self, status: int, message: str, code: str | None = None):
        super().__init__(message)
        self.status = status
        self.code = code


class HubState:
    """The stand-in's repositories; blobs live as files under `storage`, everything else in memory."""

    def __init__(self, storage: Path, tokens: set[str]):
        self.storage = storage
        self.tokens = tokens
        self.repos: dict[tuple[str, str], Repo] = {}
        self.lock = threading.Lock()
        self.failures: dict[str, int] = {}
        self.requests: list[tuple[str, str]] = []
        self._counter = 0

    # -- storage ------------------------------------------------------------------------------------------------------
    def put_blob(self, content: bytes) -> str:
        oid = git_blob_id(content)
        path = self.storage / "objects" / oid[:2] / oid[2:]
        if not path.exists():
            path.parent.mkdir(parents=True, exist_ok=True)
            tmp = path.with_suffix(".tmp")
            tmp.write_bytes(content)
            tmp.rename(path)
        return oid

    def blob(self, oid: str) -> bytes:
        return (self.storage / "objects" / oid[:2] / oid[2:]).read_bytes()

    def new_commit(self, repo: Repo, parent: str | None, tree: dict[str, str], title: str) -> Commit:
        self._counter += 1
        body = json.dumps([parent, sorted(tree.items()), title, self._counter]).encode()
        oid = hashlib.sha1(body).hexdigest()
        commit = Commit(oid, parent, dict(tree), title, _now())
        repo.commits[oid] = commit
        return commit

    def repo(self, repo_type: str, repo_id: str) -> Repo:
        repo = self.repos.get((repo_type, repo_id))
        if repo is None:
            raise HubError(404, f"Repository Not Found for {repo_type} {repo_id}", "RepoNotFound")
        return repo

    def commit_at(self, repo: Repo, revision: str) -> Commit:
        commit = repo.resolve(revision)
        if commit is None:
            raise HubError(404, f"Invalid rev id: {revision}", "RevisionNotFound")
        return commit


def _now() -> str:
    return datetime.now(UTC).replace(microsecond=0).isoformat().replace("+00:00", ".000Z")


_ID = r"(?P<repo_id>[^/]+/[^/]+)"
_T = r"(?P<type>datasets|models|spaces)"


class _Handler(BaseHTTPRequestHandler):
    server: _Server
    protocol_version = "HTTP/1.1"

    # Quiet: the tests read what happened from `state.requests`, not from stderr.
    def log_message(self, format: str, *args: Any) -> None:
        return

    @property
    def state(self) -> HubState:
        return self.server.state

    def do_GET(self) -> None:
        self._dispatch("GET")

    def do_HEAD(self) -> None:
        self._dispatch("HEAD")

    def do_POST(self) -> None:
        self._dispatch("POST")

    def do_DELETE(self) -> None:
        self._dispatch("DELETE")

    # -- plumbing -----------------------------------------------------------------------------------------------------
    def _dispatch(self, method: str) -> None:
        url = urlsplit(self.path)
        self._query = parse_qs(url.query)
        length = int(self.headers.get("Content-Length") or 0)
        self._body = self.rfile.read(length) if length else b""
        path = url.path
        for route_method, pattern, name in _ROUTES:
            if route_method != method and not (route_method == "GET" and method == "HEAD"):
                continue
            match = re.fullmatch(pattern, path)
            if match is None:
                continue
            self.state.requests.append((method, name))
            try:
                with self.state.lock:
                    if self.state.failures.get(name, 0) > 0:
                        self.state.failures[name] -= 1
                        raise HubError(500, f"injected failure on {name}")
                    args = {k: unquote(v) for k, v in match.groupdict().items() if v is not None}
                    getattr(self, f"_{name}")(**args)
            except HubError as err:
                self._send_json({"error": str(err)}, status=err.status, error_code=err.code)
            except Exception as exc:  # a stand-in bug must show up as a 500 the test sees, not a dropped connection
                self._send_json({"error": f"stand-in failure: {type(exc).__name__}: {exc}"}, status=500)
            return
        self._send_json({"error": f"no route for {method} {path}"}, status=404)

    def _send_json(
        self, payload: Any, status: int = 200, error_code: str | None = None, headers: dict[str, str] | None = None
    ) -> None:
        data = json.dumps(payload).encode()
        self.send_response(status)
        self.send_header("Content-Type", "application/json")
        self.send_header("Content-Length", str(len(data)))
        if error_code:
            self.send_header("X-Error-Code", error_code)
            self.send_header("X-Error-Message", json.loads(data).get("error", ""))
        for k, v in (headers or {}).items():
            self.send_header(k, v)
        self.end_headers()
        if self.command != "HEAD":
            self.wfile.write(data)

    def _json_body(self) -> Any:
        return json.loads(self._body or b"{}")

    def _require_write(self) -> None:
        auth = self.headers.get("Authorization", "")
        token = auth.removeprefix("Bearer ").strip() if auth.startswith("Bearer ") else None
        if token is None:
            raise HubError(401, "Invalid credentials in Authorization header: no token")
        if token not in self.state.tokens:
            raise HubError(401, "Invalid credentials in Authorization header")

    def _repo(self, type: str, repo_id: str) -> Repo:
        return self.state.repo(_REPO_TYPES[type], repo_id)

    def _base(self) -> str:
        host, port = self.server.server_address[:2]
        return f"http://{host}:{port}"

    # -- repos --------------------------------------------------------------------------------------------------------
    def _create_repo(self) -> None:
        self._require_write()
        body = self._json_body()
        repo_type = body.get("type") or "model"
        repo_id = f"{body.get('organization')}/{body['name']}" if body.get("organization") else body["name"]
        if "/" not in repo_id:
            raise HubError(400, "repo name needs a namespace on this stand-in")
        prefix = "" if repo_type == "model" else f"{repo_type}s/"
        url = f"{self._base()}/{prefix}{repo_id}"
        if (repo_type, repo_id) in self.state.repos:
            self._send_json({"error": "You already created this repo", "url": url}, status=409)
            return
        repo = Repo(repo_type, repo_id, body.get("visibility") == "private" or bool(body.get("private")), _now())
        first = self.state.new_commit(
            repo, None, {".gitattributes": self.state.put_blob(GITATTRIBUTES)}, "initial commit"
        )
        repo.branches["main"] = first.oid
        self.state.repos[(repo_type, repo_id)] = repo
        self._send_json({"url": url, "name": repo_id})

    def _validate_yaml(self) -> None:
        self._send_json({"errors": [], "warnings": []})

    def _repo_info(self, type: str, repo_id: str, revision: str = "main") -> None:
        repo = self._repo(type, repo_id)
        commit = self.state.commit_at(repo, revision)
        self._send_json(
            {
                "id": repo_id,
                "_id": hashlib.sha1(repo_id.encode()).hexdigest()[:24],
                "author": repo_id.split("/")[0],
                "sha": commit.oid,
                "private": repo.private,
                "gated": False,
                "disabled": False,
                "createdAt": repo.created_at,
                "lastModified": commit.date,
                "tags": [],
                "downloads": 0,
                "likes": 0,
                "siblings": [{"rfilename": p} for p in sorted(commit.tree)],
            }
        )

    # -- commits ------------------------------------------------------------------------------------------------------
    def _preupload(self, type: str, repo_id: str, revision: str) -> None:
        self._require_write()
        repo = self._repo(type, repo_id)
        tree = self.state.commit_at(repo, revision).tree
        files = self._json_body().get("files", [])
        self._send_json(
            {
                "files": [
                    {"path": f["path"], "uploadMode": "regular", "shouldIgnore": False, "oid": tree.get(f["path"])}
                    for f in files
                ]
            }
        )

    def _commit(self, type: str, repo_id: str, revision: str) -> None:
        self._require_write()
        repo = self._repo(type, repo_id)
        if revision not in repo.branches:
            raise HubError(404, f"Invalid rev id: {revision} is not a branch", "RevisionNotFound")
        head = self.state.commit_at(repo, revision)
        lines = [json.loads(line) for line in self._body.splitlines() if line.strip()]
        if not lines or lines[0].get("key") != "header":
            raise HubError(400, "commit payload must start with a header line")
        header = lines[0]["value"]
        if header.get("parentCommit") and header["parentCommit"] != head.oid:
            raise HubError(412, f"parent commit {header['parentCommit']} is not the head of {revision}")
        tree = dict(head.tree)
        for line in lines[1:]:
            key, value = line["key"], line["value"]
            path = value["path"]
            if key == "file":
                if value.get("encoding") != "base64":
                    raise HubError(400, f"{path}: only base64 file contents are supported")
                tree[path] = self.state.put_blob(base64.b64decode(value["content"]))
            elif key == "deletedFile":
                if tree.pop(path, None) is None:
                    raise HubError(404, f"A file with this name doesn't exist: {path}", "EntryNotFound")
            elif key == "deletedFolder":
                prefix = path.rstrip("/") + "/"
                for p in [p for p in tree if p.startswith(prefix)]:
                    del tree[p]
            else:
                raise HubError(400, f"{key}: LFS and Xet uploads are not supported by this stand-in")
        commit = self.state.new_commit(repo, head.oid, tree, header.get("summary") or "commit")
        repo.branches[revision] = commit.oid
        prefix = "" if repo.repo_type == "model" else f"{repo.repo_type}s/"
        self._send_json(
            {
                "success": True,
                "commitOid": commit.oid,
                "commitUrl": f"{self._base()}/{prefix}{repo_id}/commit/{commit.oid}",
            }
        )

    # -- refs ---------------------------------------------------------------------------------------------------------
    def _create_tag(self, type: str, repo_id: str, revision: str) -> None:
        self._require_write()
        repo = self._repo(type, repo_id)
        commit = self.state.commit_at(repo, revision)
        tag = self._json_body()["tag"]
        if tag in repo.tags:
            raise HubError(409, f"Tag {tag} already exists")
        repo.tags[tag] = commit.oid
        self._send_json({"name": tag, "ref": f"refs/tags/{tag}", "targetCommit": commit.oid})

    def _delete_tag(self, type: str, repo_id: str, tag: str) -> None:
        self._require_write()
        repo = self._repo(type, repo_id)
        if repo.tags.pop(tag, None) is None:
            raise HubError(404, f"Invalid rev id: {tag}", "RevisionNotFound")
        self._send_json({})

    def _create_branch(self, type: str, repo_id: str, branch: str) -> None:
        self._require_write()
        repo = self._repo(type, repo_id)
        if branch in repo.branches:
            raise HubError(409, f"Reference already exists: refs/heads/{branch}")
        start = self._json_body().get("startingPoint") or "main"
        repo.branches[branch] = self.state.commit_at(repo, start).oid
        self._send_json({})

    def _refs(self, type: str, repo_id: str) -> None:
        repo = self._repo(type, repo_id)

        def refs(kind: str, table: dict[str, str]) -> list[dict[str, str]]:
            return [{"name": n, "ref": f"refs/{kind}/{n}", "targetCommit": oid} for n, oid in sorted(table.items())]

        self._send_json(
            {
                "branches": refs("heads", repo.branches),
                "tags": refs("tags", repo.tags),
                "converts": [],
                "pullRequests": [],
            }
        )

    # -- listing and download -----------------------------------------------------------------------------------------
    def _entry(self, path: str, oid: str) -> dict[str, Any]:
        return {"type": "file", "oid": oid, "size": len(self.state.blob(oid)), "path": path}

    def _tree(self, type: str, repo_id: str, revision: str, path: str = "") -> None:
        commit = self.state.commit_at(self._repo(type, repo_id), revision)
        recursive = self._query.get("recursive", ["False"])[0].lower() in ("1", "true")
        prefix = path.strip("/") + "/" if path.strip("/") else ""
        if prefix and not any(p.startswith(prefix) for p in commit.tree):
            raise HubError(404, f"{path} does not exist at {revision}", "EntryNotFound")
        out: list[dict[str, Any]] = []
        folders: set[str] = set()
        for p, oid in sorted(commit.tree.items()):
            if not p.startswith(prefix):
                continue
            rest = p[len(prefix) :].split("/")
            for depth in range(1, len(rest)):
                folder = prefix + "/".join(rest[:depth])
                if folder not in folders and (recursive or depth == 1):
                    folders.add(folder)
                    out.append(
                        {
                            "type": "directory",
                            "oid": hashlib.sha1(folder.encode()).hexdigest(),
                            "size": 0,
                            "path": folder,
                        }
                    )
            if recursive or len(rest) == 1:
                out.append(self._entry(p, oid))
        self._send_json(out)

    def _paths_info(self, type: str, repo_id: str, revision: str) -> None:
        commit = self.state.commit_at(self._repo(type, repo_id), revision)
        fields = parse_qs(self._body.decode())
        out = [self._entry(p, commit.tree[p]) for p in fields.get("paths", []) if p in commit.tree]
        self._send_json(out)

    def _resolve(self, repo_id: str, revision: str, path: str, type: str = "models") -> None:
        repo = self._repo(type, repo_id)
        commit = self.state.commit_at(repo, revision)
        oid = commit.tree.get(path)
        if oid is None:
            raise HubError(404, f"Entry not found: {path}", "EntryNotFound")
        data = self.state.blob(oid)
        self.send_response(200)
        self.send_header("Content-Type", "application/octet-stream")
        self.send_header("Content-Length", str(len(data)))
        self.send_header("ETag", f'"{oid}"')
        self.send_header("X-Repo-Commit", commit.oid)
        self.end_headers()
        if self.command != "HEAD":
            self.wfile.write(data)


_ROUTES: list[tuple[str, str, str]] = [
    ("POST", r"/api/repos/create", "create_repo"),
    ("POST", r"/api/validate-yaml", "validate_yaml"),
    ("POST", rf"/api/{_T}/{_ID}/preupload/(?P<revision>[^/]+)", "preupload"),
    ("POST", rf"/api/{_T}/{_ID}/commit/(?P<revision>[^/]+)", "commit"),
    ("POST", rf"/api/{_T}/{_ID}/tag/(?P<revision>[^/]+)", "create_tag"),
    ("DELETE", rf"/api/{_T}/{_ID}/tag/(?P<tag>[^/]+)", "delete_tag"),
    ("POST", rf"/api/{_T}/{_ID}/branch/(?P<branch>[^/]+)", "create_branch"),
    ("GET", rf"/api/{_T}/{_ID}/refs", "refs"),
    ("GET", rf"/api/{_T}/{_ID}/tree/(?P<revision>[^/]+)(?:/(?P<path>.+))?", "tree"),
    ("POST", rf"/api/{_T}/{_ID}/paths-info/(?P<revision>[^/]+)", "paths_info"),
    ("GET", rf"/api/{_T}/{_ID}/revision/(?P<revision>[^/]+)", "repo_info"),
    ("GET", rf"/api/{_T}/{_ID}", "repo_info"),
    ("GET", rf"/{_T}/{_ID}/resolve/(?P<revision>[^/]+)/(?P<path>.+)", "resolve"),
    ("GET", rf"/{_ID}/resolve/(?P<revision>[^/]+)/(?P<path>.+)", "resolve"),
]


class _Server(ThreadingHTTPServer):
    daemon_threads = True
    state: HubState

    def __init__(self, *args: Any, **kwargs: Any):
        super().__init__(*args, **kwargs)
        self.open_connections: set[socket.socket] = set()

    def process_request(self, request: Any, client_address: Any) -> None:
        self.open_connections.add(request)
        super().process_request(request, client_address)

    def shutdown_request(self, request: Any) -> None:
        self.open_connections.discard(request)
        super().shutdown_request(request)

    def drop_connections(self) -> None:
        """A stopped hub must look stopped: keep-alive connections the client pooled are cut too."""
        for conn in list(self.open_connections):
            try:
                conn.shutdown(socket.SHUT_RDWR)
            except OSError:
                pass
            conn.close()
        self.open_connections.clear()


class HubStandIn:
    """Start with `start()` (binds 127.0.0.1 on a free port); `endpoint` is the URL to give huggingface_hub."""

    def __init__(self, storage: Path, tokens: set[str] | None = None):
        self.state = HubState(Path(storage), tokens or {"hf_standin_token"})
        self._server: _Server | None = None
        self._thread: threading.Thread | None = None
        self.endpoint = ""

    def start(self) -> HubStandIn:
        self._server = _Server(("127.0.0.1", 0), _Handler)
        self._server.state = self.state
        host, port = self._server.server_address[:2]
        self.endpoint = f"http://{host}:{port}"
        self._thread = threading.Thread(target=self._server.serve_forever, name="hub-standin", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        if self._server is not None:
            self._server.shutdown()
            self._server.server_close()
            self._server.drop_connections()
            self._server = None
        if self._thread is not None:
            self._thread.join(timeout=5)
            self._thread = None

    def fail_next(self, route: str, times: int = 1) -> None:
        """The next `times` requests to `route` (a name in `_ROUTES`, e.g. "create_tag") answer 500."""
        with self.state.lock:
            self.state.failures[route] = times

    def repo(self, repo_id: str, repo_type: str = "dataset") -> Repo:
        return self.state.repo(repo_type, repo_id)

    def files(self, repo_id: str, revision: str = "main", repo_type: str = "dataset") -> dict[str, bytes]:
        repo = self.repo(repo_id, repo_type)
        commit = self.state.commit_at(repo, revision)
        return {p: self.state.blob(oid) for p, oid in commit.tree.items()}

    def put_files(
        self, repo_id: str, files: dict[str, bytes], repo_type: str = "dataset", tag: str | None = None
    ) -> str:
        """Seed a repo directly (a dataset someone else pushed), returning the new commit id."""
        with self.state.lock:
            key = (repo_type, repo_id)
            if key not in self.state.repos:
                self.state.repos[key] = Repo(repo_type, repo_id, False, _now())
            repo = self.state.repos[key]
            head = repo.commits.get(repo.branches.get("main", ""))
            tree = dict(head.tree) if head else {}
            tree.update({p: self.state.put_blob(c) for p, c in files.items()})
            commit = self.state.new_commit(repo, head.oid if head else None, tree, "seed")
            repo.branches["main"] = commit.oid
            if tag:
                repo.tags[tag] = commit.oid
            return commit.oid
