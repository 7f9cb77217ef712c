"""Batch manifests: rows of a CSV or JSON file as command lines of modify / synthesize jobs."""

from __future__ import annotations

import argparse
import csv
import functools
import hashlib
import json
import os
from dataclasses import dataclass, field
from pathlib import Path

from ..errors import InputError

COMMANDS = ("modify", "synthesize", "register")
SUPPORTED = ("modify", "synthesize", "register")
BASE_COLUMNS = ("command", "model", "body", "name", "variants", "out")
TRUE, FALSE = {"1", "true", "yes", "y", "on"}, {"", "0", "false", "no", "n", "off"}
SUFFIXES = (".usda", ".usdc")


class RowError(InputError):
    """A manifest row that cannot become a job (the others still run)."""


@dataclass
class Job:
    """One manifest row: its 1-based row number, its output name and the command line it stands for.

    argv : the command's arguments without ``--out`` ; model / template : paths for the broadcast
    model ; inputs : every input file whose bytes the provenance hash covers.
    """

    row: int
    command: str
    name: str
    output: str
    argv: list = field(default_factory=list)
    model: str | None = None
    template: str | None = None
    inputs: list = field(default_factory=list)
    error: str | None = None
    digest: str | None = None


class _Parser(argparse.ArgumentParser):
    def error(self, message):
        raise RowError(message)


@functools.lru_cache(maxsize=None)
def command_parser(command: str) -> argparse.ArgumentParser:
    """The option parser of ``usdbody <command>`` (raising RowError instead of exiting); built once
    per process, since parsing leaves a parser unchanged."""
    import importlib

    mod = importlib.import_module(f"..commands.{command}", __package__)
    p = _Parser(prog=f"usdbody {command}", add_help=False)
    mod.add_arguments(p)
    return p


def read_rows(path) -> list:
    """[{column: str}] of a CSV (header row) or JSON (list of objects) manifest; InputError naming it."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: manifest does not exist (expected a .csv or .json file)")
    try:
        text = path.read_text(encoding="utf-8-sig")
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"{path}: cannot be read as UTF-8 text ({exc})") from None
    if path.suffix.lower() == ".json":
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise InputError(f"{path}: is not valid JSON ({exc.msg} at line {exc.lineno})") from None
        if not isinstance(data, list) or not all(isinstance(r, dict) for r in data):
            raise InputError(f"{path}: a JSON manifest must be a list of objects, one per job")
        rows = [{str(k): _text(v) for k, v in r.items()} for r in data]
    else:
        reader = csv.DictReader(text.splitlines())
        if not reader.fieldnames or "command" not in [f.strip() for f in reader.fieldnames]:
            raise InputError(f"{path}: a CSV manifest needs a header row with a 'command' column")
        rows = [{(k or "").strip(): (v or "").strip() for k, v in r.items() if k is not None} for r in reader]
    if not rows:
        raise InputError(f"{path}: manifest has no jobs")
    return rows


def _text(v) -> str:
    if v is None:
        return ""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, list):
        return ";".join(str(x) for x in v)
    return str(v)


def _input(value: str, base: Path) -> str:
    """A path relative to the manifest's folder when such a file exists there, else as given
    (a path relative to the working folder, or a sample's name)."""
    candidate = base / value
    return str(candidate) if not os.path.isabs(value) and candidate.exists() else value


def _option(parser, column: str):
    for action in parser._actions:
        if f"--{column.replace('_', '-')}" in action.option_strings:
            return action
    return None


def _extra(parser, column: str, value: str, base: Path) -> list:
    """argv for an extra column: a flag when the option is one, else ``--opt value``."""
    action = _option(parser, column)
    if action is None or column in ("out", "json", "body", "prim", "variant", "scans", "model"):
        raise RowError(f"column {column!r} is not an option of this command")
    if column in ("jobs", "progress"):
        raise RowError(f"column {column!r}: the batch runs each row as one job on one worker")
    flag = action.option_strings[-1]
    if action.nargs == 0:
        v = value.lower()
        if v not in TRUE | FALSE:
            raise RowError(f"column {column}={value!r}: expected true or false")
        return [flag] if v in TRUE else []
    if value == "":
        return []
    if action.type is not None and getattr(action.type, "__name__", "") == "input_path":
        value = _input(value, base)
    if action.nargs in ("+", "*"):
        return [flag, *[x for x in value.replace(";", " ").split() if x]]
    return [flag, value]


def _stem(value: str) -> str:
    return Path(value).stem


def job_of(row: dict, number: int, base: Path, suffix: str = ".usdc") -> Job:
    """The Job of manifest row ``number`` (1-based, header not counted); job.error says why it cannot run."""
    command = row.get("command", "").strip().lower()
    name = row.get("name", "").strip()
    body = row.get("body", "").strip()
    out = row.get("out", "").strip() or (name or (_stem(body) if body else f"row{number}")) + suffix
    job = Job(number, command, name or (_stem(body) if body else f"row{number}"), out)
    try:
        if command not in COMMANDS:
            raise RowError(f"command {command!r} is not one of {', '.join(COMMANDS)}")
        if command not in SUPPORTED:
            raise RowError(f"{command} jobs are not supported by this usdbody build (no `usdbody {command}` here)")
        if os.path.basename(out) != out or Path(out).suffix.lower() not in SUFFIXES:
            raise RowError(f"out {out!r}: must be a file name in --out DIR ending in .usda or .usdc")
        model = row.get("model", "").strip()
        parser = command_parser(command)
        if command == "register":
            # register: body = the scan; model (optional) = the shape prior's bodies; template column required
            if not body:
                raise RowError("column body is empty (a register job needs a scan)")
            if row.get("variants", "").strip():
                raise RowError("a register job takes no variants")
            job.model = _input(model, base) if model else None
            argv = [_input(body, base)] + (["--model", job.model] if model else [])
        else:
            if not model:
                raise RowError("column model is empty")
            job.model = _input(model, base)
            argv = [job.model]
        if command == "modify":
            if not body:
                raise RowError("column body is empty (a modify job needs a body)")
            argv.append(_input(body, base))
            if name:
                argv += ["--body", name]
            variants = [v.strip() for v in row.get("variants", "").split(";") if v.strip()]
            if not variants:
                raise RowError("column variants is empty (NAME:param=value,... joined by ';')")
            for v in variants:
                argv += ["--variant", v]
        elif command == "synthesize":
            if row.get("variants", "").strip() or body:
                raise RowError("a synthesize job takes no body or variants; give its parameters in a 'set' column")
            if name:
                argv += ["--name", name]
        for column, value in row.items():
            if column in BASE_COLUMNS or column == "" or value == "":
                continue  # an empty cell: a column another command of a mixed manifest uses
            argv += _extra(parser, column, value, base)
        args = parser.parse_args(argv + ["--out", "check.usda"])
        job.argv = argv
        job.model, job.template = args.model, getattr(args, "template", None)
        job.inputs = [p for p in (args.model, getattr(args, "body", None), job.template,
                                  *getattr(args, "scans", []), getattr(args, "examples", None),
                                  getattr(args, "landmarks", None)) if p]
    except InputError as exc:
        job.error = str(exc)
    return job


def file_digest(path, cache: dict) -> str:
    """sha256 of a file's bytes (a folder: of every file below it, by relative path), memoised."""
    path = os.path.abspath(path)
    if path not in cache:
        h = hashlib.sha256()
        if os.path.isdir(path):
            for root, dirs, files in os.walk(path):
                dirs.sort()
                for f in sorted(files):
                    full = os.path.join(root, f)
                    h.update(os.path.relpath(full, path).encode() + b"\0")
                    h.update(file_digest(full, cache).encode())
        else:
            with open(path, "rb") as f:
                for block in iter(lambda: f.read(1 << 20), b""):
                    h.update(block)
        cache[path] = h.hexdigest()
    return cache[path]


def provenance(job: Job, template_path: str | None, cache: dict) -> str:
    """The job's provenance hash: usdbody version, command, arguments and every input's bytes."""
    from .. import __version__

    files = [p for p in job.inputs + ([template_path] if template_path else []) if p]
    doc = {"usdbody": __version__, "command": job.command, "argv": job.argv[1:], "output": job.output,
           "inputs": sorted({file_digest(p, cache) for p in files})}
    return hashlib.sha256(json.dumps(doc, sort_keys=True).encode()).hexdigest()
