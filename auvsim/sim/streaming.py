"""A closed-loop run streamed to its recording as it goes, with a stop request honoured."""

from __future__ import annotations

from typing import Any

from auvsim.config.scenario import Scenario
from auvsim.plant.plants import Plant
from auvsim.sim.closed_loop import RunResult, run_closed_loop
from auvsim.cli import Interrupted


class _Stream:
    """What one streamed run has sent to ``recorder`` (see :func:`fly`): the samples sent so
    far and the last partial result seen."""

    def __init__(self, recorder: Any, prefix: str, stop: Any, send_every: int) -> None:
        self.recorder, self.prefix, self.stop, self.send_every = recorder, prefix, stop, send_every
        self.sent = 0
        self.last: RunResult | None = None

    def send(self, partial: RunResult, k_end: int) -> None:
        """The samples of ``partial`` not yet sent, up to ``k_end``, flushed within 0.2 s."""
        if self.recorder is not None and k_end > self.sent:
            self.recorder.log_samples(partial, self.sent, k_end, prefix=self.prefix)
            self.sent = k_end
            self.recorder.flush(every_s=0.2)  # on disk within 0.2 s of wall time

    def on_sample(self, k_end: int, partial: RunResult) -> None:
        """The runner's callback: send a batch when due or at a stop (then raise
        :class:`auvsim.cli.Interrupted`); an exception leaves with ``partial`` as its ``result``."""
        self.last = partial
        stop = self.stop
        try:
            stopping = stop is not None and stop.requested
            if stopping or k_end - self.sent >= self.send_every or k_end == partial.n_samples and partial.error:
                self.send(partial, k_end)
            if stopping:
                raise Interrupted(stop.signal_name)
        except BaseException as exc:
            exc.result = partial  # type: ignore[attr-defined]
            raise

    def salvage(self, exc: BaseException) -> None:
        """On an exception leaving the run: give it the samples so far as its ``result`` (if it
        has none) and send them, and the track, as far as the recorder still takes them."""
        if getattr(exc, "result", None) is None and self.last is not None:
            exc.result = self.last  # type: ignore[attr-defined]
        result = getattr(exc, "result", None)
        if self.recorder is None or result is None:
            return
        try:
            self.send(result, result.n_samples)
            self.recorder.log_track(result, prefix=self.prefix)
        except Exception:  # the recorder is what failed: the exception in flight says why
            pass


def fly(scenario: Scenario, plant: Plant, controller: Any, seed: int, recorder: Any = None, prefix: str = "",
        stop: Any = None, batch: int = 50, send_every: int = 250) -> RunResult:
    """:func:`run_closed_loop` with its samples streamed to ``recorder`` as the run goes and a
    stop request (``stop.requested``, polled every ``batch`` samples) honoured.

    Samples are sent in batches of ``send_every`` (fewer, larger column batches cost less
    per sample) and flushed to the file at most every 0.2 s of wall time; at a stop,
    everything recorded so far is sent first. An exception raised while streaming (a
    stop, a full disk) or a second Ctrl-C carries the samples so far as its ``result``.
    """
    stream = _Stream(recorder, prefix, stop, send_every)
    try:
        result = run_closed_loop(scenario, plant, controller, seed=seed, on_sample=stream.on_sample,
                                 flush_every=batch)
        stream.send(result, result.n_samples)
    except BaseException as exc:
        stream.salvage(exc)
        raise
    if recorder is not None:
        recorder.log_track(result, prefix=prefix)
    return result
