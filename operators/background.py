"""One way to run a long job: a child process of the same command line, polled on a timer, stopped as Ctrl-C would.

A job (Dataset, Inspect, any later one) subclasses ``BackgroundOperator`` and says three things:
``command`` (the child's command line, which writes a progress file), ``progress`` (the share done
and the status text a progress file's state means) and ``finished`` (what to do once the child
succeeded; returns the status line).  The base does the rest the same way for every job:

- it starts the child with its stderr in a file: a pipe that nobody reads while polling would fill
  and stall the child;
- each timer tick shows the progress in the status bar and the stage's status line;
- Esc, or the Cancel button (``rebar_synth.cancel_job``), interrupts the child, which the CLI takes as
  Ctrl-C: the command cleans up and exits, and the tick that sees it gone ends the operator CANCELLED;
- a child that fails ends it with the last line of its stderr (the CLI's one-line error) as the error;
- Blender ending the modal run (a new file, quit) and unregistering the add-on stop the child too.

Called from a script (``wait``, see ``stage.ModalOrWait``), ``execute`` waits for the child instead
and ends the same way.
"""

from __future__ import annotations

import json
import shutil
import signal
import subprocess
import tempfile
from dataclasses import dataclass
from pathlib import Path

import bpy
from bpy.props import StringProperty

from ..common.errors import UserError
from .stage import ModalOrWait, OfStage, report_done, report_error, stage_settings

# A child that exited with the CLI's Ctrl-C code (cli.main.EXIT_CANCELLED), or was killed by a signal.
CANCELLED_RETURNCODES = (130, -signal.SIGINT, -signal.SIGTERM)
PROGRESS_NAME, STDERR_NAME = "progress.json", "stderr.txt"  # in the child's temporary folder


@dataclass
class Child:
    """A running child and its folder: the progress file it writes and its stderr."""

    process: subprocess.Popen
    folder: Path
    interrupted: bool = False

    @classmethod
    def start(cls, command: list[str], folder: Path) -> Child:
        with open(folder / STDERR_NAME, "w", encoding="utf-8") as stderr:
            process = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=stderr, text=True)
        return cls(process, folder)

    @property
    def progress_file(self) -> Path:
        return self.folder / PROGRESS_NAME

    def running(self) -> bool:
        return self.process.poll() is None

    def state(self) -> dict | None:
        """The progress file's content; None before the child wrote it, or while it is half written."""
        try:
            return json.loads(self.progress_file.read_text(encoding="utf-8"))
        except (FileNotFoundError, json.JSONDecodeError):
            return None

    def interrupt(self) -> None:
        """Stop the child so that it cleans up: the CLI takes SIGTERM as Ctrl-C (on Windows, terminate
        ends it at once).  Not SIGINT: a child of a Blender started as a shell's background job
        inherits SIGINT ignored."""
        if self.running():
            self.process.terminate()
            self.interrupted = True

    def was_cancelled(self) -> bool:
        code = self.process.returncode
        return code in CANCELLED_RETURNCODES or (self.interrupted and code != 0)

    def last_error_line(self) -> str:
        """The last line of the child's stderr, without the CLI's ``error: `` (the status line says Error)."""
        text = (self.folder / STDERR_NAME).read_text(encoding="utf-8", errors="replace")
        lines = text.strip().splitlines() or [f"the background process exited with code {self.process.returncode}"]
        return lines[-1].removeprefix("error: ")

    def remove_folder(self) -> None:
        shutil.rmtree(self.folder, ignore_errors=True)


_RUNNING: dict[str, Child] = {}  # stage name -> its child: one background run of each stage per Blender session


def is_running(stage: str) -> bool:
    return stage in _RUNNING


def cancel(stage: str) -> bool:
    """Interrupt the stage's background run; False where none runs."""
    child = _RUNNING.get(stage)
    if child is None:
        return False
    child.interrupt()
    return True


def cancel_all() -> None:
    for child in _RUNNING.values():
        child.interrupt()


class BackgroundOperator(OfStage, ModalOrWait, bpy.types.Operator):
    """A stage's long job in a child process; not registered itself (see the module's docstring).  The
    stage's status line shows the run, and the stage's name is the run's name."""

    ok_returncodes = (0,)
    cancelled_status = "cancelled"

    def command(self, context, progress_file: Path) -> list[str]:
        raise NotImplementedError

    def progress(self, state: dict) -> tuple[float, str]:
        raise NotImplementedError

    def finished(self, context) -> str:
        raise NotImplementedError

    def execute(self, context):
        settings = stage_settings(context, self.stage)
        if is_running(self.stage):
            self.report({"ERROR"}, f"{self.bl_label}: already running; cancel it first")
            return {"CANCELLED"}
        folder = Path(tempfile.mkdtemp(prefix="rebar_synth_"))
        try:
            command = self.command(context, folder / PROGRESS_NAME)
        except UserError as exc:
            shutil.rmtree(folder)
            return report_error(self, settings, str(exc))
        try:
            self.child = _RUNNING[self.stage] = Child.start(command, folder)
        except OSError as exc:  # the worker's interpreter or Blender binary cannot be started
            shutil.rmtree(folder)
            return report_error(self, settings, f"cannot start '{command[0]}' ({exc.strerror or exc})")
        settings.status = "starting"
        if self.wait:
            self._wait()
            return self._end(context)
        return self.start_ticks(context, steps=100, every_s=0.5)

    def _wait(self) -> None:
        try:
            self.child.process.wait()
        except KeyboardInterrupt:  # Ctrl-C in a headless Blender: the child stops and cleans up too
            self.child.interrupt()
            self.child.process.wait()

    def modal(self, context, event):
        if event.type == "ESC":
            self.child.interrupt()
        elif event.type != "TIMER":
            return {"PASS_THROUGH"}
        if not self.child.running():
            return self._end(context)
        self._show_progress(context)
        return {"RUNNING_MODAL"}

    def cancel(self, context):  # Blender ends the modal run (a new file, quit): the child goes too
        self.child.interrupt()
        super().cancel(context)
        self._forget()

    def _show_progress(self, context) -> None:
        settings = stage_settings(context, self.stage)
        if self.child.interrupted:
            settings.status = "cancelling: waiting for the background process to clean up"
        elif (state := self.child.state()) is not None:
            share, settings.status = self.progress(state)
            context.window_manager.progress_update(int(100 * share))

    def _forget(self) -> None:
        if _RUNNING.get(self.stage) is self.child:  # not a later run of the same stage
            del _RUNNING[self.stage]

    def _end(self, context) -> set[str]:
        self.stop_ticks(context)
        self._forget()
        try:
            return self._outcome(context, stage_settings(context, self.stage))
        finally:
            self.child.remove_folder()

    def _outcome(self, context, settings) -> set[str]:
        if self.child.was_cancelled():
            settings.status = self.cancelled_status
            return {"CANCELLED"}
        if self.child.process.returncode not in self.ok_returncodes:
            return report_error(self, settings, self.child.last_error_line())
        return report_done(self, settings, self.finished(context))


class REBAR_OT_cancel_job(bpy.types.Operator):
    """Stop the stage's background run as Ctrl-C would (what each job keeps is in its status line)"""

    bl_idname = "rebar_synth.cancel_job"
    bl_label = "Cancel"

    job: StringProperty(name="Job", description="The stage whose background run to stop: dataset or inspect")

    def execute(self, context):
        if not cancel(self.job):
            self.report({"ERROR"}, f"job: '{self.job}' has no background run; running: {sorted(_RUNNING) or 'none'}")
            return {"CANCELLED"}
        return {"FINISHED"}
