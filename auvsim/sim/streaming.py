"""A closed-loop run streamed to its recording as it goes, with a stop request honoured."""

from __future__ import annotations

from typing import Any

from auvsim.config.scenario import Scenario
from auvsim.plant.plants import Plant
from auvsim.sim.closed_loop import RunResult
from auvsim.cli import Interrupted


def fly(scenario: Scenario, plant: Plant, controller: Any, seed: int, recorder: Any = None, prefix: str = "",
        stop: Any = None, batch: int = 50, send_every: int = 250) -> RunResult:
    """:func:`run_closed_loop` with its samples streamed to ``recorder`` as the run goes and a
    stop request (``stop.requested``, polled every ``batch`` samples) honoured.

    Samples are sent in batches of ``send_every`` (fewer, larger column batches cost less
    per sample) and flushed to the file at most every 0.2 s of wall time; at a stop,
    everything recorded so far is sent first. An exception raised while streaming (a
    stop, a full disk) or a second Ctrl-C carries the samples so far as its ``result``.
    """
    from auvsim.sim.closed_loop import run_closed_loop

    sent = [0]
    last: list[RunResult | None] = [None]

    def send(partial: RunResult, k_end: int) -> None:
        if recorder is not None and k_end > sent[0]:
            recorder.log_samples(partial, sent[0], k_end, prefix=prefix)
            sent[0] = k_end
            recorder.flush(every_s=0.2)  # on disk within 0.2 s of wall time

    def on_sample(k_end: int, partial: RunResult) -> None:
        last[0] = partial
        try:
            stopping = stop is not None and stop.requested
            if stopping or k_end - sent[0] >= send_every or k_end == partial.n_samples and partial.error:
                send(partial, k_end)
            if stopping:
                raise Interrupted(stop.signal_name)
        except BaseException as exc:
            exc.result = partial  # type: ignore[attr-defined]
            raise

    try:
        result = run_closed_loop(scenario, plant, controller, seed=seed, on_sample=on_sample, flush_every=batch)
        send(result, result.n_samples)
    except BaseException as exc:
        if getattr(exc, "result", None) is None and last[0] is not None:
            exc.result = last[0]  # type: ignore[attr-defined]
        if recorder is not None and getattr(exc, "result", None) is not None:
            try:
                send(exc.result, exc.result.n_samples)  # type: ignore[attr-defined]
                recorder.log_track(exc.result, prefix=prefix)  # type: ignore[attr-defined]
            except Exception:
                pass
        raise
    if recorder is not None:
        recorder.log_track(result, prefix=prefix)
    return result
