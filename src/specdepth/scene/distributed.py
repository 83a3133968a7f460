"""Fan sample indices out over a Ray cluster (``specdepth generate --ray``).

One Ray actor per worker process imports Blender once (:mod:`specdepth.scene.worker`, exactly as
the local worker processes do) and renders the indices it is handed, one at a time, straight
into the output folder with :func:`specdepth.scene.blender.render_sample`'s atomic rename. The
output folder (and any ``--textures``/``--hdris`` folder) must therefore be a path that every
node sees: a shared filesystem mounted at the same place. Each actor checks that it sees the
dataset the driver opened before it is given work.

Sample ``i`` depends only on (seed, i), so which node renders which index changes nothing in
the files. Ray is the optional extra ``specdepth[distributed]``; nothing here imports it at
module level.
"""

from __future__ import annotations

import json
import logging
import os
import shutil
import signal
import socket
import sys
import tempfile
from collections import deque
from collections.abc import Callable
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

from specdepth import __version__
from specdepth.errors import InputError
from specdepth.scene.dataset import DATASET_FILE
from specdepth.scene.sampling import GENERATOR_VERSION
from specdepth.scene.settings import SamplingSettings

INSTALL_HINT = "pip install 'specdepth[distributed]'"
LOCAL = "auto"
#: Where a local instance (``--ray auto``) listens: this machine only.
LOOPBACK = "127.0.0.1"
#: Seconds to wait for a TCP connection to a cluster address before calling it unreachable.
CONNECT_TIMEOUT_S = 5.0
_POLL_S = 0.5
# Ray's socket paths are <temp>/ray-xxxxxxxx/session_<date>_<pid>/sockets/plasma_store: about
# 77 characters after the system temporary folder, and a Unix socket path must stay under 108.
_MAX_TEMP_ROOT = 30

#: Events reported while rendering: (kind, index, info) with kind "start" (info: node),
#: "done" (seconds), "skip", "fail" (traceback text; index -1 - n for a failure that is not a
#: sample's) or "warn" (index None, info: a one-line message).
EventCallback = Callable[[str, "int | None", object], None]


def import_ray():
    """The ``ray`` module, or the one-line InputError that says how to install it."""
    try:
        import ray
    except ImportError:
        raise InputError(f"--ray needs Ray, which is not installed: {INSTALL_HINT}") from None
    return ray


# ---------------------------------------------------------------------------------------------
# Connecting


def _split_address(address: str) -> tuple[str, int]:
    text = address.strip()
    for scheme in ("ray://", "http://", "https://"):
        if text.startswith(scheme):
            text = text[len(scheme):]
    host, sep, port = text.rpartition(":")
    host = host.strip("[]")
    if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise InputError(f"--ray must be 'auto' or HOST:PORT of a Ray head node (the address "
                         f"'ray start --head' prints, e.g. 10.0.0.5:6379), got {address!r}")
    return host, int(port)


def check_reachable(address: str, timeout: float = CONNECT_TIMEOUT_S) -> None:
    """Raise a one-line InputError unless something that speaks gRPC (HTTP/2, as Ray's GCS
    does) answers at ``address``: Ray itself retries an unreachable address for minutes."""
    host, port = _split_address(address)
    hint = "pass the address 'ray start --head' printed on the head node, or --ray auto for this machine"
    try:
        with socket.create_connection((host, port), timeout=timeout) as s:
            if os.environ.get("RAY_USE_TLS", "0") not in ("", "0"):
                return  # TLS first: no plain HTTP/2 preface to check
            s.settimeout(timeout)
            # HTTP/2 client preface + an empty SETTINGS frame; a gRPC server answers with SETTINGS
            s.sendall(b"PRI * HTTP/2.0\r\n\r\nSM\r\n\r\n" + b"\x00\x00\x00\x04\x00\x00\x00\x00\x00")
            reply = s.recv(9)
    except socket.gaierror as err:
        raise InputError(f"--ray {address}: unknown host {host!r} ({err.strerror}); {hint}") from None
    except TimeoutError:
        raise InputError(f"--ray {address}: no answer within {timeout:g} s; {hint}") from None
    except OSError as err:
        raise InputError(f"--ray {address}: no Ray cluster there ({err.strerror or err}); {hint}") from None
    if len(reply) < 4 or reply[3] != 0x04:
        raise InputError(f"--ray {address}: something answers there, but not a Ray head node (no gRPC); {hint}")


def _short_temp_root() -> str:
    """A new folder under the system temporary folder, short enough for Ray's socket paths."""
    base = tempfile.gettempdir()
    if len(base) > _MAX_TEMP_ROOT and os.path.isdir("/tmp"):
        base = "/tmp"  # e.g. macOS's /var/folders/...: too long for Ray's sockets
    return tempfile.mkdtemp(prefix="ray-", dir=base)


@dataclass
class Cluster:
    """A Ray connection made by :func:`connect`; :meth:`close` undoes what connect did."""

    ray: object
    description: str
    cpus: int
    _shutdown: bool = True
    _temp_dir: str | None = None
    _actors: list = field(default_factory=list)

    def close(self) -> None:
        for actor in self._actors:
            try:
                self.ray.kill(actor)
            except Exception:
                pass
        self._actors.clear()
        if self._shutdown and self.ray.is_initialized():
            self.ray.shutdown()
        if self._temp_dir and not os.environ.get("SPECDEPTH_DEBUG"):
            shutil.rmtree(self._temp_dir, ignore_errors=True)
        self._temp_dir = None

    def __enter__(self) -> Cluster:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _quiet_environment() -> None:
    # No usage-stats notice (and no attempt to report them); the user's own setting wins.
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")


def connect(address: str) -> Cluster:
    """Connect to Ray: ``auto`` starts a local instance on this machine (or joins the cluster of
    ``RAY_ADDRESS`` when that is set, as Ray does), ``HOST:PORT`` joins that cluster. A process
    that has already called ``ray.init()`` keeps its connection for ``auto`` (and
    :meth:`Cluster.close` leaves it open). Every problem is a one-line InputError."""
    ray = import_ray()
    address = address.strip()
    if address == LOCAL and ray.is_initialized():
        return _describe(ray, "the Ray instance this process is connected to", shutdown=False)
    env_address = os.environ.get("RAY_ADDRESS", "").strip()
    if address == LOCAL and env_address and env_address != LOCAL:
        address = env_address
    _quiet_environment()
    quiet = {"log_to_driver": False, "logging_level": logging.ERROR}
    if address == LOCAL:
        temp = _short_temp_root()
        try:
            with _captured_stderr():
                # address="local": a new instance; RAY_ADDRESS (if "auto") is not consulted again
                # bound to the loopback address: a local instance needs no network interface
                ray.init(address="local", include_dashboard=False, _temp_dir=temp,
                         _node_ip_address=LOOPBACK, **quiet)
        except Exception as err:
            shutil.rmtree(temp, ignore_errors=True)
            raise InputError(f"--ray auto: could not start a local Ray instance: {_one_line(err)}") from None
        cluster = _describe(ray, "a local Ray instance", shutdown=True)
        cluster._temp_dir = temp
        return cluster
    check_reachable(address)
    try:
        with _captured_stderr():
            ray.init(address=address, **quiet)
    except Exception as err:
        raise InputError(f"--ray {address}: could not connect ({_one_line(err)}); is it the address "
                         "'ray start --head' printed (GCS port, default 6379)?") from None
    return _describe(ray, f"the Ray cluster at {address}", shutdown=True)


@contextmanager
def _captured_stderr():
    """Keep what Ray's C++ core prints on file descriptor 2 while connecting (retry warnings, a
    notice about its authentication token) off the terminal; shown with SPECDEPTH_DEBUG=1."""
    sys.stderr.flush()
    saved = os.dup(2)
    with tempfile.TemporaryFile() as log:
        os.dup2(log.fileno(), 2)
        try:
            yield
        finally:
            sys.stderr.flush()
            os.dup2(saved, 2)
            os.close(saved)
            if os.environ.get("SPECDEPTH_DEBUG"):
                log.seek(0)
                sys.stderr.write(log.read().decode(errors="replace"))


def _one_line(err: BaseException) -> str:
    lines = [line.strip() for line in str(err).splitlines() if line.strip()]
    return lines[0] if lines else type(err).__name__


def _last_line(err: BaseException, limit: int = 160) -> str:
    """The last line of an error's text (for Ray's errors, the remote exception itself), cut to
    its first sentence when long (Ray's "worker died" text runs to a paragraph)."""
    lines = [line.strip() for line in str(err).splitlines() if line.strip()]
    text = lines[-1] if lines else type(err).__name__
    end = text.find(". ")
    return text[: end + 1] if len(text) > limit and end > 0 else text


def _describe(ray, where: str, shutdown: bool) -> Cluster:
    cpus = int(ray.cluster_resources().get("CPU", 0))
    nodes = sum(1 for n in ray.nodes() if n.get("Alive"))
    return Cluster(ray, f"{where} ({nodes} node{'s' if nodes != 1 else ''}, {cpus} CPUs)", cpus, shutdown)


# ---------------------------------------------------------------------------------------------
# The actor


class RenderActor:
    """One render process on some node: imports Blender once, renders one index per call.

    Wrapped with ``ray.remote`` at run time (this module must import without Ray)."""

    def __init__(self, out: str, mode: str, seed: int, settings: SamplingSettings) -> None:
        try:  # Ctrl-C is the driver's: it stops feeding and lets this render finish
            signal.signal(signal.SIGINT, signal.SIG_IGN)
        except ValueError:  # not the main thread
            pass
        from specdepth.scene.worker import load_renderer, silence_output

        self.out = out
        silence_output()
        self._render = load_renderer(mode, out, seed, settings)

    def ready(self, settings: dict) -> dict:
        """Where this actor runs and whether it can write into the dataset the driver opened."""
        problem = None
        path = Path(self.out) / DATASET_FILE
        try:
            seen = json.loads(path.read_text()).get("settings")
        except (OSError, ValueError) as err:
            problem = f"cannot read {path} ({getattr(err, 'strerror', None) or err})"
        else:
            if seen != settings:
                problem = f"{path} there holds another dataset"
        return {"node": socket.gethostname(), "pid": os.getpid(), "problem": problem,
                "specdepth_version": __version__, "generator_version": GENERATOR_VERSION}

    def render(self, index: int):
        return self._render(index)


# ---------------------------------------------------------------------------------------------
# Fan-out


def _actor_problem(info: dict) -> str | None:
    there = (info["specdepth_version"], info["generator_version"])
    if there != (__version__, GENERATOR_VERSION):
        return (f"it has specdepth {there[0]} (scene generator {there[1]}), this machine {__version__} "
                f"({GENERATOR_VERSION}): install the same specdepth on every node")
    if info["problem"]:
        return (f"{info['problem']}: the output folder must be on a filesystem every node shares, "
                "at the same path")
    return None


def render_on_cluster(cluster: Cluster, out: str | Path, indices: list[int], mode: str, seed: int,
                      settings: SamplingSettings, dataset: dict, workers: int,
                      on_event: EventCallback, on_stop: Callable[[int], None] | None = None) -> bool:
    """Render ``indices`` with ``workers`` actors on ``cluster``, reporting each outcome to
    ``on_event``; ``dataset`` is the manifest's ``settings`` (each actor checks it sees it).

    Each actor holds at most one index at a time, so at most ``workers`` renders are in flight
    and the indices still waiting stay here. On Ctrl-C no new index is handed out, the renders
    in flight finish (and are reported), and True is returned; a second Ctrl-C kills the actors
    (their temporary folders are removed by the next run). Returns whether it was interrupted."""
    ray = cluster.ray
    pending = deque(indices)
    if not pending:
        return False
    out = str(Path(out).resolve())
    dataset = json.loads(json.dumps(dataset))  # as the actors read it from dataset.json
    Actor = ray.remote(num_cpus=1, max_restarts=0)(RenderActor)
    n = max(1, min(workers, len(pending)))
    actors = [Actor.remote(out, mode, seed, settings) for _ in range(n)]
    cluster._actors.extend(actors)
    starting = {a.ready.remote(dataset): a for a in actors}  # ref -> actor
    in_flight: dict = {}  # ref -> (actor, index)
    idle: list = []
    node_of: dict = {}
    alive = len(actors)
    stopping = False
    failures = 0

    def fail_rest(reason: str) -> None:
        while pending:
            on_event("fail", pending.popleft(), reason)

    def feed() -> None:
        while idle and pending and not stopping:
            actor = idle.pop()
            index = pending.popleft()
            in_flight[actor.render.remote(index)] = (actor, index)
            on_event("start", index, node_of.get(actor))

    def step() -> None:
        nonlocal alive, failures
        refs = list(in_flight) + ([] if stopping else list(starting))
        if not refs:
            return
        done, _ = ray.wait(refs, num_returns=1, timeout=_POLL_S)
        for ref in done:
            if ref in starting:
                actor = starting.pop(ref)
                try:
                    info = ray.get(ref)
                    problem = _actor_problem(info)
                except Exception as err:  # the actor could not start (no Blender there, ...)
                    info, problem = {"node": "?"}, _last_line(err)
                if problem is None:
                    node_of[actor] = info["node"]
                    idle.append(actor)
                    continue
                ray.kill(actor)
                alive -= 1
                on_event("warn", None, f"Ray worker on {info['node']} not used: {problem}")
                if alive == 0:
                    failures += 1
                    on_event("fail", -failures, f"no Ray worker could start: {problem}")
                    fail_rest("no Ray worker left to render it")
                continue
            actor, index = in_flight.pop(ref)
            try:
                kind, detail = ray.get(ref)
            except Exception as err:  # the actor died (crash, out of memory, node lost)
                alive -= 1
                on_event("fail", index, f"Ray worker on {node_of.get(actor, '?')} died: {_last_line(err)}")
                if alive == 0:
                    fail_rest("no Ray worker left to render it")
                continue
            on_event(kind, index, detail)
            idle.append(actor)
        feed()

    interrupted = False
    try:
        while (pending and (starting or in_flight or idle)) or in_flight:
            step()
    except KeyboardInterrupt:
        interrupted = stopping = True
        if on_stop is not None:
            on_stop(len(in_flight))
        try:
            while in_flight:
                step()
        except KeyboardInterrupt:
            pass  # the caller's close() kills the actors
    for actor in actors:
        ray.kill(actor)
    cluster._actors.clear()
    return interrupted
