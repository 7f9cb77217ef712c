"""The ``usdbody`` console command: parse, call the API, map errors to exit codes."""

from __future__ import annotations

import argparse
import contextlib
import importlib
import os
import sys
import warnings

# Byte-identical outputs need one BLAS thread: threaded OpenBLAS sums in an order that depends on
# the thread count. Set before numpy or scipy load their BLAS; threadpoolctl covers loaded ones.
from .threads import BLAS as _BLAS_THREADS

for _name in _BLAS_THREADS:
    os.environ.setdefault(_name, "1")

from .errors import InputError, UsdBodyError

# (module under usdbody.commands, in the order --help lists them)
COMMANDS = (
    "import_makehuman",
    "validate",
    "population",
    "import_meshes",
    "register",
    "measure",
    "rig",
    "fit",
    "report",
    "evaluate",
    "modify",
    "synthesize",
    "animate",
    "export_variant",
    "export_gltf",
    "preview",
    "export_mesh",
    "batch",
    "crowd",
    "samples",
    "plugin_path",
    "demo",
    "adopt_template",
    "transfer",
)


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, exit 2, as argparse does, but without the usage dump
        self.exit(2, f"usdbody: error: {message} (see '{self.prog} --help')\n")


def command_module(name: str) -> str | None:
    """The module under usdbody.commands of a command name as typed (``export-variant``), or None."""
    module = name.replace("-", "_")
    return module if module in COMMANDS and name == module.replace("_", "-") else None


def build_parser(only: str | None = None) -> argparse.ArgumentParser:
    """The whole command line, or (``only``, a command's module name) the one subcommand being run:
    each command's options import what its help needs, so building all 24 costs a quarter second."""
    parser = _Parser(prog="usdbody", description=(
        "Identity-preserving body-shape modification for UsdSkel assets: make a registered body fatter or "
        "thinner, change its hip-to-waist ratio or stature, and get back animatable USD variants."))
    from . import __version__

    parser.add_argument("--version", action="version", version=f"usdbody {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for name in (only,) if only else COMMANDS:
        try:
            mod = importlib.import_module(f".commands.{name}", __package__)
        except ModuleNotFoundError as exc:
            if exc.name == f"{__package__}.commands.{name}":
                continue  # not built yet in this checkout
            raise
        p = sub.add_parser(mod.NAME, help=mod.HELP, description=getattr(mod, "DESCRIPTION", mod.HELP),
                           formatter_class=argparse.RawDescriptionHelpFormatter)
        mod.add_arguments(p)
        p.set_defaults(_run=mod.run)
    return parser


class Terminated(BaseException):
    """SIGTERM, raised in the main thread so that temp files are removed as on Ctrl-C (exit 143)."""


def _on_sigterm(signum, frame):
    raise Terminated()


@contextlib.contextmanager
def _quiet_cpp_stderr():
    """Keep what C++ code (USD's TF_WARN, its memory-mapping notes) writes to file descriptor 2 off the
    terminal, while Python's sys.stderr (usdbody's own one-line messages) still reaches it.

    USDBODY_USD_DIAGNOSTICS=1 turns this off, to see USD's raw diagnostics when debugging.
    """
    if os.environ.get("USDBODY_USD_DIAGNOSTICS") == "1":
        yield
        return
    try:
        saved = os.dup(2)
    except OSError:
        yield
        return
    old_stderr = sys.stderr
    try:
        uses_fd2 = sys.stderr is not None and sys.stderr.fileno() == 2
    except (AttributeError, OSError, ValueError):
        uses_fd2 = False  # captured (pytest, demo's redirect): it does not write to fd 2 at all
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        if uses_fd2:
            sys.stderr.flush()
            sys.stderr = open(os.dup(saved), "w", buffering=1, encoding=old_stderr.encoding,
                              errors=old_stderr.errors)
        os.dup2(devnull, 2)
        yield
    finally:
        os.dup2(saved, 2)
        os.close(saved)
        os.close(devnull)
        if uses_fd2:
            sys.stderr.close()
            sys.stderr = old_stderr


def _show_warning(message, category, filename, lineno, file=None, line=None):
    print(f"usdbody: warning: {message}", file=sys.stderr)


def _silence_stdout():
    """Point stdout at /dev/null so the interpreter's final flush cannot raise again."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError, AttributeError):  # stdout is not a real file (tests, the demo)
        pass


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser(command_module(str(argv[0])) if argv else None)
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:
        return int(exc.code or 0)
    if not getattr(args, "_run", None):
        parser.print_help(sys.stderr)
        return 2
    old = warnings.showwarning
    warnings.showwarning = _show_warning
    # One BLAS thread, so results do not depend on the machine's core count. threadpoolctl
    # limits the libraries loaded now (numpy's); scipy's own OpenBLAS, which only the commands
    # that need it load, reads OPENBLAS_NUM_THREADS when it loads. (Loading scipy.linalg here
    # instead cost every command 0.16-0.24 s: scipy's array-API layer imports numpy.f2py,
    # numpy.testing and numpy.ma.)
    import numpy  # noqa: F401
    from threadpoolctl import threadpool_limits

    saved_env = {k: os.environ.get(k) for k in _BLAS_THREADS}
    os.environ.update({k: "1" for k in _BLAS_THREADS})

    import signal
    import threading

    on_main = threading.current_thread() is threading.main_thread()
    old_term = signal.signal(signal.SIGTERM, _on_sigterm) if on_main else None
    try:
        from .usdio import holding_layers

        with threadpool_limits(limits=1), _quiet_cpp_stderr(), holding_layers():
            rc = int(args._run(args) or 0)
        sys.stdout.flush()  # here, not at exit, so a closed pipe is caught below
        return rc
    except BrokenPipeError:
        # The reader went away (`usdbody measure ... | head`): stop quietly, as Unix tools do.
        _silence_stdout()
        return 141
    except InputError as exc:
        print(f"usdbody {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except UsdBodyError as exc:
        print(f"usdbody {args.command}: failed: {exc}", file=sys.stderr)
        return 1
    except RuntimeError as exc:  # pxr.Tf.ErrorException: a corrupt USD file read lazily, deep in a reader
        from .usdio.stage import usd_error

        err = usd_error(exc)
        if err is None:
            raise
        print(f"usdbody {args.command}: error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"usdbody {args.command}: interrupted", file=sys.stderr)
        return 130
    except Terminated:
        print(f"usdbody {args.command}: terminated (SIGTERM); nothing was left half-written", file=sys.stderr)
        return 143
    finally:
        warnings.showwarning = old
        for k, v in saved_env.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
        if on_main:
            signal.signal(signal.SIGTERM, old_term)


if __name__ == "__main__":
    sys.exit(main())
