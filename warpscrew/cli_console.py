"""What the command line says, and through which channel.

Every message goes through :mod:`logging` under the ``warpscrew`` logger, printed on stderr
as ``warpscrew: <message>`` (``warpscrew: warning: ...`` from WARNING up); the level is INFO
unless ``-v`` (DEBUG), ``-q`` (WARNING) or ``--log-level``. Python ``warnings`` raised during a
command are logged as warnings too (one channel). The summary and ``--json`` stay on stdout.

Warp's own start-up chatter is kept out: its log level is WARNING, and the native library's
"Could not find or load the NVIDIA CUDA driver" line, which it writes straight to the process's
stderr from C, is captured while Warp initialises and dropped when the run asks for the CPU
(logged at DEBUG); for a CUDA device it is a warning. Kernel compilation, which takes tens of
seconds the first time a scene's kernel variants are built and nothing afterwards (Warp's
kernel cache), is announced with one line per module compiled: Warp's messages come through
its public logger protocol (``wp.set_logger``), its module loads reported at its INFO level, and
nothing of Warp's private modules is used.
"""

from __future__ import annotations

import logging
import os
import re
import sys
import warnings
from typing import Any

log = logging.getLogger("warpscrew")

#: the names ``--log-level`` accepts
LEVELS = ("debug", "info", "warning", "error")

#: the log record attribute that marks a design-rule message the summary carries instead
DESIGN_RULE = "design_rule"

_CUDA_DRIVER_LINE = "Could not find or load the NVIDIA CUDA driver"
_warp_started = False


class _StderrHandler(logging.StreamHandler):
    """A handler writing to whatever ``sys.stderr`` is at the time (pytest swaps it)."""

    _warpscrew = True

    def __init__(self) -> None:
        super().__init__(sys.stderr)

    @property  # type: ignore[override]
    def stream(self) -> Any:
        return sys.stderr

    @stream.setter
    def stream(self, value: Any) -> None:  # StreamHandler.__init__ sets it
        pass


class _Formatter(logging.Formatter):
    def format(self, record: logging.LogRecord) -> str:
        text = record.getMessage()
        if record.levelno >= logging.WARNING:
            return f"warpscrew: {record.levelname.lower()}: {text}"
        return f"warpscrew: {text}"


class _DesignRuleFilter(logging.Filter):
    """Design-rule messages are one line of the run's summary; on the console only with -v."""

    def __init__(self, verbose: bool) -> None:
        super().__init__()
        self.verbose = verbose

    def filter(self, record: logging.LogRecord) -> bool:
        return self.verbose or not getattr(record, DESIGN_RULE, False)


def level_from_args(args: Any) -> int:
    """``--log-level`` (a name or number), else DEBUG for ``-v``, WARNING for ``-q``, INFO."""
    name = getattr(args, "log_level", None)
    if name:  # argparse checked it is one of LEVELS
        return int(logging.getLevelName(str(name).upper()))
    if getattr(args, "verbose", 0):
        return logging.DEBUG
    if getattr(args, "log_quiet", False):
        return logging.WARNING
    return logging.INFO


def configure_logging(level: int) -> None:
    """The ``warpscrew`` logger on stderr at ``level`` (replacing a previous call's handler)."""
    for h in list(log.handlers):
        if getattr(h, "_warpscrew", False):
            log.removeHandler(h)
    handler = _StderrHandler()
    handler.setFormatter(_Formatter())
    handler.addFilter(_DesignRuleFilter(level <= logging.DEBUG))
    log.addHandler(handler)
    log.setLevel(level)
    log.propagate = False


class warnings_to_log:  # noqa: N801 - a context manager used like a function
    """Within the block, a shown Python warning is a ``warpscrew`` log warning."""

    def __enter__(self) -> warnings_to_log:
        self._saved = warnings.showwarning

        def show(message: Any, category: Any, filename: str, lineno: int, *a: Any, **k: Any):
            if issubclass(category, DeprecationWarning):
                log.warning("%s: %s", category.__name__, message)
            else:
                log.warning("%s", message)

        warnings.showwarning = show
        return self

    def __exit__(self, *exc: Any) -> None:
        warnings.showwarning = self._saved


def init_warp(device: str) -> None:
    """``wp.init()`` with Warp's start-up kept off the console (see the module docstring)."""
    global _warp_started
    import warp as wp

    if _warp_started:  # wp.init() once per process; later calls return at once
        return
    if hasattr(wp.config, "log_level"):
        wp.config.log_level = logging.WARNING
    captured = ""
    try:
        sys.stderr.flush()
        saved = os.dup(2)
    except (OSError, ValueError, AttributeError):  # no real fd 2: nothing to capture
        wp.init()
        _warp_started = True
        return
    import tempfile

    with tempfile.TemporaryFile() as tmp:
        try:
            os.dup2(tmp.fileno(), 2)
            wp.init()
        finally:
            os.dup2(saved, 2)
            os.close(saved)
        _warp_started = True
        tmp.seek(0)
        captured = tmp.read().decode("utf-8", errors="replace")
    on_cuda = str(device).startswith("cuda")
    for line in captured.splitlines():
        if not line.strip():
            continue
        if _CUDA_DRIVER_LINE in line and not on_cuda:
            log.debug("%s", line.strip())
        else:
            log.warning("%s", line.strip())


#: Warp's module-load line, e.g. "Module warpscrew.kernels.fibre 85b9f3f load on device 'cpu'
#: took 1950.00 ms  (compiled)" (the hash is left out when strip_hash is set)
_MODULE_LOAD = re.compile(
    r"^\s*Module (\S+) .*load on device '([^']+)' took ([0-9.]+) ms\s+\((compiled|cached)\)"
)


class _WarpLogger:
    """Warp's messages through the ``warpscrew`` logger (``wp.set_logger``, Warp's public
    logger protocol): a module compiled is a progress line, the first one on a device also says
    that the kernels are being compiled; a module loaded from the cache and Warp's other info
    and debug lines go to DEBUG; warnings and errors stay warnings and errors."""

    def __init__(self) -> None:
        self.compiled = 0
        self.devices: set[str] = set()

    def debug(self, message: str) -> None:
        log.debug("%s", message)

    def info(self, message: str) -> None:
        match = _MODULE_LOAD.match(message)
        if match is None or match.group(4) != "compiled":
            log.debug("%s", message.strip())
            return
        name, device, ms = match.group(1), match.group(2), float(match.group(3))
        if device not in self.devices:
            self.devices.add(device)
            log.info("compiling kernels for %s (first run, cached afterwards)", device)
        self.compiled += 1
        log.info("  compiled module %d: %s (%.1f s)", self.compiled, name, ms / 1000.0)

    def warning(self, message: str, category: Any = None, stacklevel: int = 1) -> None:
        log.warning("%s", message)

    def error(self, message: str) -> None:
        log.error("%s", message)


def announce_compiles() -> None:
    """One line per kernel module that Warp compiles (not found in its kernel cache), the first
    on each device preceded by "compiling kernels for DEVICE (first run, cached afterwards)": the
    progress of a first run, which otherwise is silent for a minute. Warp reports a module load
    when it ends, at its INFO level, through the logger installed here."""
    import warp as wp

    if isinstance(wp.get_logger(), _WarpLogger):
        return
    wp.set_logger(_WarpLogger())
    wp.config.log_level = wp.LOG_INFO
