"""What every operator of a panel stage shares: its settings group, its status line, how a user mistake is reported."""

import bpy
from bpy.props import BoolProperty

from ..common.errors import UserError


class OfStage:
    """A class that works on one stage's settings, named in its class statement:
    ``class REBAR_OT_sample_cameras(StageOperator, stage="capture")``."""

    stage = ""

    def __init_subclass__(cls, stage: str = "", **kwargs):
        super().__init_subclass__(**kwargs)
        cls.stage = stage or cls.stage


def stage_settings(context, stage: str):
    """The settings group of ``stage`` ("generate", "capture", ...) on ``scene.rebar_synth``."""
    return getattr(context.scene.rebar_synth, stage)


def report_error(operator: bpy.types.Operator, settings, message: str) -> set[str]:
    """Show ``message`` in the stage's status line and as an error report; the operator is cancelled."""
    settings.status = f"Error: {message}"
    operator.report({"ERROR"}, message)
    return {"CANCELLED"}


def report_done(operator: bpy.types.Operator, settings, message: str) -> set[str]:
    settings.status = message
    operator.report({"INFO"}, f"Rebar Synth: {message}")
    return {"FINISHED"}


class StageOperator(OfStage, bpy.types.Operator):
    """An undoable operator that does its work in one call; not registered itself.  A subclass
    implements ``run``, which returns the status line or raises UserError."""

    bl_options = {"REGISTER", "UNDO"}

    def execute(self, context):
        settings = stage_settings(context, self.stage)
        try:
            message = self.run(context, settings)
        except UserError as exc:
            return report_error(self, settings, str(exc))
        return report_done(self, settings, message)

    def run(self, context, settings) -> str:
        raise NotImplementedError


class ModalOrWait:
    """A long job: from the panel's button (invoke) the operator returns at once and the job goes on
    in ``modal`` on timer events, with Esc to cancel; from a script (execute) the whole job is done
    before it returns, unless called with ``wait=False`` (what invoke does).  A headless Blender runs
    no event loop, so there only waiting finishes the job.  A subclass's execute reads ``self.wait``."""

    wait: BoolProperty(name="Wait", default=True, options={"HIDDEN", "SKIP_SAVE"},
                       description="Do the whole job before returning; off: go on in the background on timer events")
    timer = None

    def invoke(self, context, event):
        self.wait = False
        return self.execute(context)

    def start_ticks(self, context, steps: int, every_s: float) -> set[str]:
        """Go modal: a timer event every ``every_s`` seconds, a status-bar progress of ``steps``."""
        window_manager = context.window_manager
        window_manager.progress_begin(0, steps)
        self.timer = window_manager.event_timer_add(every_s, window=context.window)
        window_manager.modal_handler_add(self)
        return {"RUNNING_MODAL"}

    def cancel(self, context):  # Blender ends the modal run (a new file, quit)
        self.stop_ticks(context)

    def stop_ticks(self, context) -> None:
        """Undo ``start_ticks``; nothing where it never ran (waiting) or already stopped."""
        if self.timer is not None:
            context.window_manager.event_timer_remove(self.timer)
            context.window_manager.progress_end()
            self.timer = None
