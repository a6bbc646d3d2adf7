"""`coopnav up`'s progress bar (rich): sim time, speed factor, services alive."""

from __future__ import annotations


class ProgressBar:
    def __init__(self, duration_s: float):
        from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

        self.bar = Progress(
            TextColumn("[bold]sim"),
            BarColumn(),
            TextColumn("{task.completed:7.0f}/{task.total:.0f} s"),
            TextColumn("x{task.fields[rtf]:5.1f}"),
            TextColumn("alive {task.fields[alive]}"),
            TimeElapsedColumn(),
            transient=False,
        )
        self.task = self.bar.add_task("run", total=duration_s, rtf=0.0, alive="0")
        self.bar.start()

    def update(self, sim_s: float, rtf: float, alive: int, expected: int) -> None:
        self.bar.update(self.task, completed=sim_s, rtf=rtf, alive=f"{alive}/{expected}")

    def close(self) -> None:
        self.bar.stop()
