"""Terminal output: one console on stderr, stage spinners with elapsed time."""

from __future__ import annotations

import time
from collections.abc import Iterator
from contextlib import contextmanager

from rich.console import Console

console = Console(stderr=True, highlight=False)


@contextmanager
def stage(text: str) -> Iterator[None]:
    """Show a spinner while the block runs, then a tick line with its wall time."""
    start = time.perf_counter()
    with console.status(text + " ..."):
        yield
    console.print(f"[green]✓[/green] {text} [dim]({time.perf_counter() - start:.2f} s)[/dim]")
