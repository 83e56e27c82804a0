"""``hdiff-replay``: open a run's Rerun recording in the viewer.

    hdiff-replay <run id | path/to/file.rrd> [--tracking-uri URI] [--artifact rollouts.rrd]
                 [--dest DIR] [--web] [--port N] [--grpc-port N] [--print-only]

A run id is looked up in the MLflow store (``--tracking-uri``, else
``$MLFLOW_TRACKING_URI``, else ``sqlite:///mlflow.db``) and its artifact is downloaded to
``--dest`` (default ``<tmp>/hdiff-replay/<run id>``); a training run without it stands for
its final evaluation run (tag ``hdiff.eval_run``, which a re-evaluation never changes), and
an evaluation run's own id, a re-evaluation's say, replays that evaluation. The file must
pass ``rerun rrd verify`` (a truncated recording is refused), then opens in the native
viewer (``rerun <file> --bind 127.0.0.1``) or, with ``--web``, is served on loopback only:
``rerun <file> --bind 127.0.0.1 --web-viewer --web-viewer-port N --port M``; open the
printed ``http://127.0.0.1:N`` address in a browser. ``--web`` refuses to start while N or
M is taken (an old server would show its own recording), and Ctrl-C or SIGTERM stops the
server with it. ``--print-only`` prints the file and the command instead of running it.
"""

from __future__ import annotations

import argparse
import os
import shlex
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from hdiff.tracking.recording import rerun_executable, verify_rrd

DEFAULT_ARTIFACT = "rollouts.rrd"
WEB_PORT = 9090
GRPC_PORT = 9876


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="hdiff-replay",
        description="Open a Rerun recording (.rrd) of an hdiff run in the Rerun viewer.",
    )
    parser.add_argument("target", help="MLflow run id (a training run stands for its final "
                        "evaluation; an evaluation run's id, e.g. a re-evaluation's, replays "
                        "that one), or path to an .rrd file")
    parser.add_argument(
        "--tracking-uri",
        default=None,
        help="MLflow store (default: $MLFLOW_TRACKING_URI, else sqlite:///mlflow.db)",
    )
    parser.add_argument(
        "--artifact",
        default=DEFAULT_ARTIFACT,
        help=f"artifact path of the recording in the run (default: {DEFAULT_ARTIFACT})",
    )
    parser.add_argument(
        "--dest", default=None, help="download folder (default: <tmp>/hdiff-replay/<run id>)"
    )
    parser.add_argument(
        "--web", action="store_true", help="serve the web viewer on 127.0.0.1 instead"
    )
    parser.add_argument(
        "--port", type=int, default=WEB_PORT, help=f"web viewer HTTP port (default {WEB_PORT})"
    )
    parser.add_argument(
        "--grpc-port",
        type=int,
        default=GRPC_PORT,
        help=f"data port the web viewer reads from (default {GRPC_PORT})",
    )
    parser.add_argument(
        "--print-only", action="store_true", help="print the file and the command, run nothing"
    )
    return parser


def _is_recording_path(target: str) -> bool:
    return target.endswith((".rrd", ".rbl")) or "/" in target or Path(target).exists()


def resolve_recording(
    target: str,
    tracking_uri: str | None = None,
    artifact: str = DEFAULT_ARTIFACT,
    dest: str | Path | None = None,
) -> Path:
    """Local ``.rrd`` for ``target``: the path itself, or the run's downloaded artifact;
    for a training run (no such artifact), that of its final evaluation run."""
    if _is_recording_path(target):
        path = Path(target).expanduser()
        if not path.is_file():
            raise FileNotFoundError(
                f"no recording at {path}; pass an existing .rrd file or an MLflow run id"
            )
        return path.resolve()
    from hdiff.tracking.store import TAG, download_artifact, get_run

    folder = Path(dest) if dest is not None else Path(tempfile.gettempdir()) / "hdiff-replay"
    try:
        return download_artifact(target, artifact, folder / target, tracking_uri)
    except FileNotFoundError:
        child = get_run(target, tracking_uri).data.tags.get(f"{TAG}eval_run")
        if child is None:
            raise
    print(f"run {target} is a training run: replaying its evaluation run {child}")
    return download_artifact(child, artifact, folder / child, tracking_uri)


def viewer_command(path: Path, web: bool, port: int, grpc_port: int) -> list[str]:
    """The ``rerun`` command line that shows ``path``."""
    cmd = [rerun_executable(), str(path), "--bind", "127.0.0.1"]
    if web:
        cmd += ["--web-viewer", "--web-viewer-port", str(port), "--port", str(grpc_port)]
    return cmd


def check_ports_free(ports: list[int]) -> None:
    """``ValueError`` naming the first of ``ports`` that a server holds on 127.0.0.1."""
    for port in ports:
        with socket.socket() as probe:
            probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            try:
                probe.bind(("127.0.0.1", port))
            except OSError as err:
                raise ValueError(
                    f"port {port} on 127.0.0.1 is taken ({err.strerror}), maybe by an "
                    "earlier hdiff-replay --web that still serves its own recording; stop "
                    "it or pass --port/--grpc-port") from err


class _Terminated(Exception):
    pass


def _raise_terminated(_signum, _frame) -> None:
    raise _Terminated


STOP_SIGNALS = {signal.SIGINT, signal.SIGTERM}


def _default_stop_signals() -> None:
    """Default, unblocked SIGINT and SIGTERM: a parent that blocks or ignores them (as
    one of the test suite's earlier tests leaves its process) must not make this process
    or the viewer deaf to them; blocked masks and ignored signals survive exec."""
    signal.pthread_sigmask(signal.SIG_UNBLOCK, STOP_SIGNALS)
    for sig in STOP_SIGNALS:
        signal.signal(sig, signal.SIG_DFL)


def run_viewer(cmd: list[str]) -> int:
    """Run ``cmd`` in a session of its own and stop it (and its children) when this
    process gets Ctrl-C or SIGTERM; the exit status: the viewer's, 130 or 143."""
    signal.pthread_sigmask(signal.SIG_UNBLOCK, STOP_SIGNALS)
    signal.signal(signal.SIGINT, signal.default_int_handler)
    proc = subprocess.Popen(cmd, start_new_session=True, preexec_fn=_default_stop_signals)
    previous = signal.signal(signal.SIGTERM, _raise_terminated)
    try:
        return proc.wait()
    except KeyboardInterrupt:
        return 130
    except _Terminated:
        return 143
    finally:
        signal.signal(signal.SIGTERM, previous)
        stop_session(proc)


def stop_session(proc: subprocess.Popen, grace: float = 10.0) -> None:
    """Stop every process of ``proc``'s session: SIGTERM, then SIGKILL after ``grace`` s.
    The whole group, not only ``proc``: the ``rerun`` launcher can exit and leave the
    viewer binary it started running (seen once on a loaded machine)."""
    for sig, wait in ((signal.SIGTERM, grace), (signal.SIGKILL, 5.0)):
        try:
            os.killpg(proc.pid, sig)
        except ProcessLookupError:
            return
        deadline = time.monotonic() + wait
        while time.monotonic() < deadline:
            proc.poll()                        # reap the launcher, so it leaves the group
            try:
                os.killpg(proc.pid, 0)
            except ProcessLookupError:
                return
            time.sleep(0.1)


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    for name in ("port", "grpc_port"):
        if not 0 <= getattr(args, name) <= 65535:
            _parser().error(f"--{name.replace('_', '-')} must be a port number in 0..65535")
    try:
        path = resolve_recording(args.target, args.tracking_uri, args.artifact, args.dest)
        verify_rrd(path)
        cmd = viewer_command(path, args.web, args.port, args.grpc_port)
        print(f"recording: {path}")
        print(f"command: {shlex.join(cmd)}")
        if args.print_only:
            return 0
        if args.web:
            check_ports_free([args.port, args.grpc_port])
    except (ValueError, FileNotFoundError) as err:
        print(f"hdiff-replay: error: {err}", file=sys.stderr)
        return 2
    if args.web:
        print(f"web viewer: http://127.0.0.1:{args.port} (Ctrl-C to stop)", flush=True)
    rc = run_viewer(cmd)
    if rc not in (0, 130, 143) and not args.web:
        print(
            "hdiff-replay: the native viewer failed (no display?); "
            "try --web and open the printed address in a browser",
            file=sys.stderr,
        )
    return rc


if __name__ == "__main__":
    sys.exit(main())
